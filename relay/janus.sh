#!/bin/sh
# Starts Debian's Janus (package janus) as the relay of one mbasic stream: its configuration
# written into DIR from this folder's templates, the streaming plugin's mountpoint taking the
# encoder's sealed datagrams (--send-to HOST:INGEST_PORT) and handing each, as one binary
# data-channel message, to every WebRTC viewer. Only the streaming plugin and the HTTP API are
# loaded. Runs Janus in the foreground (exec): stop it with SIGTERM.
#
#   relay/janus.sh DIR [--api-port 8088] [--ingest-port 5004] [--ingest-iface 127.0.0.1]
#                      [--mountpoint 1] [--ice-iface IFACE] [--secrets FILE]
#
# The secrets (the API's, the admin API's, the streaming plugin's admin_key, the
# mountpoint's pin) are DIR/secrets.env, made on first start (readable by its owner only),
# or FILE's. Janus gathers no loopback candidates: on one machine, give it an interface
# (tests: a dummy interface in a network namespace, --ice-iface).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
[ $# -ge 1 ] || { echo "usage: $0 DIR [--api-port P] [--ingest-port P] [--ingest-iface ADDR] [--mountpoint ID] [--ice-iface IFACE] [--secrets FILE]" >&2; exit 2; }
dir=$1; shift
api_port=8088 ingest_port=5004 ingest_iface=127.0.0.1 mountpoint=1 ice_iface="" secrets=""
while [ $# -gt 0 ]; do
  case "$1" in
    --api-port) api_port=$2; shift 2 ;;
    --ingest-port) ingest_port=$2; shift 2 ;;
    --ingest-iface) ingest_iface=$2; shift 2 ;;
    --mountpoint) mountpoint=$2; shift 2 ;;
    --ice-iface) ice_iface=$2; shift 2 ;;
    --secrets) secrets=$2; shift 2 ;;
    *) echo "$0: unknown option $1" >&2; exit 2 ;;
  esac
done
for n in "$api_port" "$ingest_port" "$mountpoint"; do
  case "$n" in ''|*[!0-9]*) echo "$0: ports and the mountpoint are numbers" >&2; exit 2 ;; esac
done
command -v janus >/dev/null || { echo "$0: janus is not installed (Debian package janus: ./mbasic.sh installs it)" >&2; exit 8; }
mkdir -p "$dir"
[ -n "$secrets" ] || secrets="$dir/secrets.env"
if [ ! -f "$secrets" ]; then
  (umask 077
   for name in API_SECRET ADMIN_SECRET ADMIN_KEY PIN; do
     echo "$name=$(head -c 18 /dev/urandom | od -An -tx1 | tr -d ' \n')"
   done > "$secrets")
fi
# shellcheck disable=SC1090
. "$secrets"
ice=""
[ -n "$ice_iface" ] && ice="ice_enforce_list = \"$ice_iface\""
lib=$(dirname "$(dpkg -L janus | grep '/plugins/libjanus_streaming.so$' | head -1)")/..
subst() {
  sed -e "s|@LIB@|$lib|g" -e "s|@DIR@|$dir|g" -e "s|@API_PORT@|$api_port|g" -e "s|@INGEST_PORT@|$ingest_port|g" \
      -e "s|@INGEST_IFACE@|$ingest_iface|g" -e "s|@MOUNTPOINT@|$mountpoint|g" -e "s|@ICE@|$ice|g" \
      -e "s|@API_SECRET@|$API_SECRET|g" -e "s|@ADMIN_SECRET@|$ADMIN_SECRET|g" -e "s|@ADMIN_KEY@|$ADMIN_KEY|g" -e "s|@PIN@|$PIN|g" "$1"
}
(umask 077
 for f in janus.jcfg janus.plugin.streaming.jcfg janus.transport.http.jcfg; do subst "$here/$f.in" > "$dir/$f"; done)
exec janus -F "$dir" -C "$dir/janus.jcfg" -L "$dir/janus.log" -o
