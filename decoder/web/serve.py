#!/usr/bin/python3
"""Serves the browser viewer's folder on 127.0.0.1 (the demo's web server; any static server
will do). With --report FILE it also takes the page's report lines (the page's #report=/report)
and appends them to FILE: the tests and the benchmark read what each browser decoded there.
"""
import argparse
import functools
import http.server
import os
import sys
import threading


class Handler(http.server.SimpleHTTPRequestHandler):
    extensions_map = dict(http.server.SimpleHTTPRequestHandler.extensions_map, **{".wasm": "application/wasm"})
    report_path = None
    lock = threading.Lock()
    max_report_bytes = 8 << 20  # one POST: a second of frames' lines is a few kilobytes, a snapshot a few hundred

    def do_POST(self):
        length = int(self.headers.get("Content-Length", "0") or 0)
        if self.path != "/report" or not self.report_path or length <= 0 or length > self.max_report_bytes:
            self.send_error(404 if self.path != "/report" or not self.report_path else 413)
            return
        body = self.rfile.read(length)
        with self.lock, open(self.report_path, "ab") as out:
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
    p.add_argument("--report", help="append the page's report lines to this file")
    a = p.parse_args()
    if a.report:
        Handler.report_path = a.report
    server = http.server.ThreadingHTTPServer((a.bind, a.port), functools.partial(Handler, directory=a.dir))
    print(f"serve.py: serving http://{a.bind}:{server.server_address[1]}/ from {a.dir}", file=sys.stderr, flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
