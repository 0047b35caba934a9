#!/usr/bin/python3
"""A WebRTC viewer of a Janus streaming mountpoint that hands each data-channel message on
as one UDP datagram: a native `mbasic-decoder --in-band --listen HOST:PORT` then decodes
the stream as if the encoder sent it there. Janus's HTTP API (create, attach, watch,
start, long-poll for events, keep-alive), aiortc (Debian's python3-aiortc) for the peer
connection; the data channel is opened unordered with no retransmits (UDP-like: a late
datagram is worth nothing to the decoder). It never sees inside the datagrams: they stay
sealed from the encoder to the decoder.

  relay/janus_bridge.py --janus http://HOST:8088/janus --secrets DIR/secrets.env \
      --mountpoint 1 --forward 127.0.0.1:5006 [--seconds N] [--stats FILE]

Exit status: 0 after --seconds (or SIGTERM), 2 bad arguments, 9 Janus refused or the
connection failed. --stats writes a JSON summary (messages, bytes, first message's time).
"""
import argparse
import asyncio
import json
import random
import signal
import socket
import string
import sys
import time
import urllib.error
import urllib.request

from aiortc import RTCPeerConnection, RTCSessionDescription

KEEPALIVE_S = 25  # Janus's session_timeout is 60 s


def fail(code, message):
    print(f"janus_bridge: {message}", file=sys.stderr)
    sys.exit(code)


def read_secrets(path):
    values = {}
    try:
        with open(path) as f:
            for line in f:
                if "=" in line:
                    k, v = line.strip().split("=", 1)
                    values[k] = v
    except OSError as e:
        fail(2, f"cannot read {path}: {e}")
    for k in ("API_SECRET", "PIN"):
        if k not in values:
            fail(2, f"{path} has no {k}")
    return values


class Janus:
    def __init__(self, url, secret):
        self.url, self.secret = url.rstrip("/"), secret

    def _call(self, path, body=None, timeout=10):
        tid = "".join(random.choice(string.ascii_letters) for _ in range(12))
        if body is None:
            req = urllib.request.Request(f"{self.url}{path}?maxev=1&apisecret={self.secret}")
        else:
            body = dict(body, transaction=tid, apisecret=self.secret)
            req = urllib.request.Request(f"{self.url}{path}", json.dumps(body).encode(), {"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return json.loads(r.read())

    async def call(self, path, body=None, timeout=10):
        return await asyncio.get_running_loop().run_in_executor(None, self._call, path, body, timeout)


async def run(args, secrets):
    host, _, port = args.forward.rpartition(":")
    try:
        forward = (host.strip("[]"), int(port))
    except ValueError:
        fail(2, f"--forward {args.forward}: HOST:PORT")
    udp = socket.socket(socket.AF_INET6 if ":" in forward[0] else socket.AF_INET, socket.SOCK_DGRAM)
    janus = Janus(args.janus, secrets["API_SECRET"])
    try:
        session = (await janus.call("", {"janus": "create"}))["data"]["id"]
        handle = (await janus.call(f"/{session}", {"janus": "attach", "plugin": "janus.plugin.streaming"}))["data"]["id"]
        ack = await janus.call(f"/{session}/{handle}",
                               {"janus": "message", "body": {"request": "watch", "id": args.mountpoint, "pin": secrets["PIN"]}})
    except (urllib.error.URLError, OSError, KeyError) as e:
        fail(9, f"Janus at {args.janus}: {e}")
    if ack.get("janus") == "error":
        fail(9, f"Janus refused: {ack}")
    offer = None
    deadline = time.monotonic() + 10
    while offer is None and time.monotonic() < deadline:
        ev = await janus.call(f"/{session}", timeout=35)  # a long poll: one event, or a keep-alive after 30 s
        if ev.get("janus") == "event":
            data = ev.get("plugindata", {}).get("data", {})
            if "error" in data:
                fail(9, f"Janus refused to watch mountpoint {args.mountpoint}: {data['error']}")
            if "jsep" in ev:
                offer = ev["jsep"]
    if offer is None:
        fail(9, "Janus sent no offer")

    # first_message_monotonic_us: CLOCK_MONOTONIC, the clock of the encoder's capture_us on
    # the same machine (a test compares them).
    stats = {"messages": 0, "bytes": 0, "first_message_s": None, "first_message_monotonic_us": None, "open_monotonic_us": None}
    started = time.monotonic()
    pc = RTCPeerConnection()
    await pc.setRemoteDescription(RTCSessionDescription(sdp=offer["sdp"], type=offer["type"]))
    channel = pc.createDataChannel("JanusDataChannel", ordered=False, maxRetransmits=0)

    def on_message(message):
        if isinstance(message, str):
            return  # Janus's own text messages, if any; the stream is binary
        if stats["first_message_s"] is None:
            stats["first_message_s"] = time.monotonic() - started
            stats["first_message_monotonic_us"] = int(time.monotonic() * 1e6)
        stats["messages"] += 1
        stats["bytes"] += len(message)
        udp.sendto(message, forward)

    channel.on("message", on_message)
    def on_open():
        stats["open_monotonic_us"] = int(time.monotonic() * 1e6)
        print("janus_bridge: receiving", file=sys.stderr, flush=True)

    channel.on("open", on_open)

    @pc.on("datachannel")
    def on_datachannel(ch):
        ch.on("message", on_message)

    await pc.setLocalDescription(await pc.createAnswer())
    await janus.call(f"/{session}/{handle}", {"janus": "message", "body": {"request": "start"},
                                              "jsep": {"type": pc.localDescription.type, "sdp": pc.localDescription.sdp}})

    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for s in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(s, stop.set)
    end = started + args.seconds if args.seconds > 0 else None
    last_keepalive = time.monotonic()
    while not stop.is_set() and (end is None or time.monotonic() < end):
        try:
            await asyncio.wait_for(stop.wait(), timeout=0.5)
        except asyncio.TimeoutError:
            pass
        if time.monotonic() - last_keepalive > KEEPALIVE_S:
            await janus.call(f"/{session}", {"janus": "keepalive"})
            last_keepalive = time.monotonic()
    await pc.close()
    try:
        await janus.call(f"/{session}", {"janus": "destroy"})
    except (urllib.error.URLError, OSError):
        pass
    if args.stats:
        with open(args.stats, "w") as f:
            json.dump(stats, f)
    print(json.dumps(dict(stats, kind="summary")), file=sys.stderr)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--janus", required=True, help="Janus's HTTP API, http://HOST:PORT/janus")
    p.add_argument("--secrets", required=True, help="relay/janus.sh's secrets.env (API_SECRET, PIN)")
    p.add_argument("--mountpoint", type=int, default=1)
    p.add_argument("--forward", required=True, help="HOST:PORT the datagrams go to (mbasic-decoder --in-band --listen)")
    p.add_argument("--seconds", type=float, default=0, help="stop after this long (0: at SIGTERM)")
    p.add_argument("--stats", help="write a JSON summary here")
    args = p.parse_args()
    asyncio.run(run(args, read_secrets(args.secrets)))


if __name__ == "__main__":
    main()
