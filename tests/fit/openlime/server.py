#!/usr/bin/env python3
"""A static file server bound to 127.0.0.1 for the OpenLIME client test (tests/fit/openlime_test.sh).

Serves ROOT over HTTP; POST /result stores the request body in OUT; POST /log appends the body
(the page's console) to OUT.log; POST /NAME.png (NAME of [a-z0-9_]) stores a canvas screenshot
beside OUT. OpenLIME's sources import their siblings without the ".js"
suffix (`import { Tile } from "./Tile"`, resolved by its bundler): a GET of a missing path is
answered with PATH.js when that exists, as a bundler would resolve it. Usage:
  server.py ROOT PORTFILE OUT   (prints nothing; writes the chosen port to PORTFILE)
"""
import http.server
import os
import re
import sys


def main():
    root, portfile, out = sys.argv[1], sys.argv[2], sys.argv[3]
    portfile, out = os.path.abspath(portfile), os.path.abspath(out)
    os.chdir(root)

    class Handler(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def translate_path(self, path):
            local = super().translate_path(path)
            if not os.path.exists(local) and os.path.isfile(local + ".js"):
                return local + ".js"
            return local

        def do_POST(self):
            n = int(self.headers.get("Content-Length", "0"))
            body = self.rfile.read(n)
            if self.path == "/log":
                with open(out + ".log", "ab") as f:
                    f.write(body + b"\n")
            elif re.fullmatch(r"/[a-z0-9_]+\.png", self.path):
                with open(os.path.join(os.path.dirname(out), self.path[1:]), "wb") as f:
                    f.write(body)
            else:
                with open(out + ".tmp", "wb") as f:
                    f.write(body)
                os.replace(out + ".tmp", out)
            self.send_response(200)
            self.send_header("Content-Length", "0")
            self.end_headers()

    Handler.extensions_map[".js"] = "text/javascript"
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    with open(portfile + ".tmp", "w") as f:
        f.write(str(server.server_address[1]))
    os.replace(portfile + ".tmp", portfile)
    server.serve_forever()


if __name__ == "__main__":
    main()
