#!/usr/bin/env bash
# The installation as a user gets it, twice: `cmake --install` into a staging root (DESTDIR),
# and the Debian package CPack makes, installed by dpkg into a throwaway root. In each, the
# installed daemons run with the installed configs (flags on top: 127.0.0.1, a fresh key),
# find their data beside them (no build tree, no MBASIC_DATA_DIR) and make a session.
# usage: package_test.sh BUILD_DIR
set -euo pipefail
build=$(cd "$1" && pwd)
work=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$work"' EXIT
unset MBASIC_DATA_DIR
fail() { echo "package_test: $*" >&2; exit 1; }

# The files an installation must have, under root R (prefix /usr).
check_tree() {
  local r=$1
  for f in usr/bin/mbasic-encoder usr/bin/mbasic-decoder usr/bin/mbasic-loopback; do
    [ -x "$r/$f" ] || fail "$f is missing or not executable in $r"
  done
  for f in etc/mbasic/encoder.toml etc/mbasic/decoder.toml usr/share/mbasic/head.off usr/share/mbasic/cgal_head.annotation.json \
           usr/share/mbasic/makehuman_head.zae usr/share/mbasic/makehuman_head.annotation.json usr/share/mbasic/scripts/blink.json usr/share/mbasic/scripts/asymmetry.json \
           usr/share/mbasic/scripts/talk.json usr/lib/systemd/system/mbasic-encoder.service usr/lib/systemd/system/mbasic-decoder.service \
           usr/lib/x86_64-linux-gnu/wireshark/plugins/mbasic.lua usr/share/doc/mbasic/running.md \
           usr/share/mbasic/web/index.html usr/share/mbasic/web/viewer.js usr/share/mbasic/web/mbasic_viewer.wasm usr/share/mbasic/web/head.obj; do
    [ -s "$r/$f" ] || fail "$f is missing in $r"
  done
  grep -q '^ExecStart=mbasic-decoder --config /etc/mbasic/decoder.toml' "$r/usr/lib/systemd/system/mbasic-decoder.service" ||
    fail "the decoder's unit does not start the installed daemon with its config"
}

# The installed pair under root R, with its configs: a session of 60 frames, rendered.
run_pair() {
  local r=$1 tag=$2 key=$work/$2.key
  (umask 077; od -An -tx1 -N32 /dev/urandom | tr -d ' \n' > "$key"; echo >> "$key")
  "$r/usr/bin/mbasic-encoder" --config "$r/etc/mbasic/encoder.toml" --source synthetic:talk --frames 60 \
    --control 127.0.0.1:0 --key "$key" --wait-decoders 1 --stats-interval 0 2> "$work/$tag.enc.log" &
  local enc=$! port=""
  for _ in $(seq 200); do
    port=$(grep -oE 'control on 127\.0\.0\.1:[0-9]+' "$work/$tag.enc.log" | grep -oE '[0-9]+$' || true)
    [ -n "$port" ] && break
    kill -0 $enc 2>/dev/null || break
    sleep 0.1
  done
  [ -n "$port" ] || { cat "$work/$tag.enc.log" >&2; fail "$tag: the installed encoder did not listen"; }
  EGL_PLATFORM=surfaceless "$r/usr/bin/mbasic-decoder" --config "$r/etc/mbasic/decoder.toml" --connect "127.0.0.1:$port" \
    --key "$key" --listen 127.0.0.1:0 --record-video "$work/$tag.avi" --stats-interval 0 2> "$work/$tag.dec.log" ||
    { cat "$work/$tag.dec.log" >&2; fail "$tag: the installed decoder failed"; }
  wait $enc || { cat "$work/$tag.enc.log" >&2; fail "$tag: the installed encoder failed"; }
  grep -q '"decoded":60' "$work/$tag.dec.log" || { cat "$work/$tag.dec.log" >&2; fail "$tag: the decoder did not decode 60 frames"; }
  [ -s "$work/$tag.avi" ] || fail "$tag: no video rendered"
  # Without its data the decoder says where it looked, and fails.
  mkdir -p "$work/empty"
  local rc=0
  MBASIC_DATA_DIR=$work/empty "$r/usr/bin/mbasic-decoder" --render-expression smile --out "$work/x.png" 2> "$work/$tag.nodata.log" || rc=$?
  [ $rc -ne 0 ] && grep -q "$work/empty/makehuman_head.annotation.json" "$work/$tag.nodata.log" || fail "$tag: a missing data folder is not a clear error"
  rc=0
  "$r/usr/bin/mbasic-decoder" --data-dir "$work/nonexistent" --render-expression smile --out "$work/x.png" 2>/dev/null || rc=$?
  [ $rc -eq 2 ] || fail "$tag: --data-dir of a folder that does not exist is not refused (exit $rc)"
  echo "package_test: $tag: the installed pair made a session (60 frames decoded, rendered)"
}

# 1. cmake --install into a staging root.
DESTDIR="$work/stage" cmake --install "$build" --prefix /usr --component runtime > /dev/null
check_tree "$work/stage"
run_pair "$work/stage" staged

# 2. The Debian package, into a throwaway dpkg root. Its dependencies are the host's (the
#    binaries run on the host's libraries): each must be a package installed here.
(cd "$build" && cpack -G DEB > "$work/cpack.log" 2>&1) || { cat "$work/cpack.log" >&2; fail "cpack failed"; }
deb=$(ls "$build"/packages/mbasic_*.deb | head -n 1)
depends=$(dpkg-deb -f "$deb" Depends)
[ -n "$depends" ] || fail "the package declares no dependencies"
for d in $(echo "$depends" | tr ',' '\n' | sed -e 's/([^)]*)//g' -e 's/|.*//' | tr -d ' '); do
  dpkg-query -W -f='${Status}' "$d" 2>/dev/null | grep -q 'install ok installed' || fail "dependency $d is not a package installed here"
done
root=$work/root
mkdir -p "$root/var/lib/dpkg/info" "$root/var/lib/dpkg/updates"
touch "$root/var/lib/dpkg/status" "$root/var/lib/dpkg/available"
dpkg --root="$root" --force-not-root --force-depends --log=/dev/null -i "$deb" > "$work/dpkg.log" 2>&1 ||
  { cat "$work/dpkg.log" >&2; fail "dpkg -i failed"; }
dpkg --root="$root" -s mbasic | grep -q '^Status: install ok installed' || fail "dpkg does not list mbasic as installed"
grep -q '/etc/mbasic/decoder.toml' "$root/var/lib/dpkg/info/mbasic.conffiles" || fail "the configs are not conffiles"
check_tree "$root"
run_pair "$root" package
echo "package_test: $(basename "$deb"): $(du -h "$deb" | cut -f1), depends on: $depends"
