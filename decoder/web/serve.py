#!/usr/bin/python3
"""Serves the browser viewer's folder on 127.0.0.1 (the demo's web server; any static server
will do). With --report-dir DIR it also takes the pages' report lines (a page's
#report=/report/NAME) and appends them to DIR/NAME.jsonl: the tests and the benchmark read
what each browser decoded there.
"""
import argparse
import functools
import http.server
import os
import re
import sys
import threading


class Handler(http.server.SimpleHTTPRequestHandler):
    extensions_map = dict(http.server.SimpleHTTPRequestHandler.extensions_map, **{".wasm": "application/wasm"})
    report_dir = None
    lock = threading.Lock()
    max_report_bytes = 8 << 20  # one POST: a second of frames' lines is a few kilobytes, a snapshot a few hundred

    def do_POST(self):
        name = re.fullmatch(r"/report/([A-Za-z0-9_-]{1,64})", self.path)
        try:
            length = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            length = -1
        if not name or not self.report_dir:
            self.send_error(404)
            return
        if length <= 0 or length > self.max_report_bytes:
            self.send_error(413 if length > 0 else 411)
            return
        body = self.rfile.read(length)
        with self.lock, open(os.path.join(self.report_dir, name.group(1) + ".jsonl"), "ab") as out:
            out.write(body if body.endswith(b"\n") else body + b"\n")
        self.send_response(204)
        self.end_headers()

    def log_message(self, fmt, *args):  # quiet: the tests read stderr for the start line only
        pass


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--dir", default=os.path.dirname(os.path.abspath(__file__)), help="the folder to serve (this script's)")
    p.add_argument("--bind", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8090, help="0: any free port")
    p.add_argument("--report-dir", help="append each page's report lines to DIR/NAME.jsonl")
    a = p.parse_args()
    if a.report_dir:
        if not os.path.isdir(a.report_dir):
            p.error(f"--report-dir {a.report_dir}: not a folder")
        Handler.report_dir = a.report_dir
    server = http.server.ThreadingHTTPServer((a.bind, a.port), functools.partial(Handler, directory=a.dir))
    print(f"serve.py: serving http://{a.bind}:{server.server_address[1]}/ from {a.dir}", file=sys.stderr, flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
