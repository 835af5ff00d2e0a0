#!/usr/bin/env python3
"""A static file server bound to 127.0.0.1 for the OpenLIME client test (tests/fit/openlime_test.sh).

Serves ROOT over HTTP; POST /result stores the request body in OUT. Usage:
  server.py ROOT PORTFILE OUT   (prints nothing; writes the chosen port to PORTFILE)
"""
import http.server
import os
import sys


def main():
    root, portfile, out = sys.argv[1], sys.argv[2], sys.argv[3]
    os.chdir(root)

    class Handler(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def do_POST(self):
            n = int(self.headers.get("Content-Length", "0"))
            body = self.rfile.read(n)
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
