#!/usr/bin/env python3
"""A static file server bound to 127.0.0.1 for the OpenLIME client test (tests/fit/openlime_test.sh).

Serves ROOT over HTTP; POST /result stores the request body in OUT; POST /log appends the body
(the page's console) to OUT.log; POST /NAME.png (NAME of [a-z0-9_]) stores a canvas screenshot
beside OUT. OpenLIME's sources import their siblings without the ".js"
suffix (`import { Tile } from "./Tile"`, resolved by its bundler): such imports are rewritten to
"./Tile.js" as the module is served (and a GET of a missing PATH is answered with PATH.js), as
a bundler would resolve them; the files themselves are never copied or changed. Usage:
  server.py ROOT PORTFILE OUT   (prints nothing; writes the chosen port to PORTFILE)
"""
import http.server
import os
import re
import sys

# `from "./X"` / `import "./X"` / `import("./X")` with a relative target.
IMPORT = re.compile(r"""(\bfrom\s*|\bimport\s*\(?\s*)(["'])(\.{1,2}/[^"'\n]+?)\2""")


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

        def do_GET(self):
            # A module's extensionless relative imports are rewritten to their ".js" URL as it
            # is served, so that every module has one URL: answering "./Layout" with Layout.js
            # alone would load it twice (two module instances; LayoutTiles.js would then
            # register its layouts on a Layout nobody else uses).
            local = self.translate_path(self.path.split("?", 1)[0])
            if not local.endswith(".js") or not os.path.isfile(local):
                return super().do_GET()
            with open(local, encoding="utf-8") as f:
                text = f.read()
            here = os.path.dirname(local)

            def fix(m):
                target = m.group(3)
                if not target.endswith(".js") and os.path.isfile(os.path.join(here, target + ".js")):
                    target += ".js"
                return m.group(1) + m.group(2) + target + m.group(2)

            text = IMPORT.sub(fix, text)
            body = text.encode("utf-8")
            self.send_response(200)
            self.send_header("Content-Type", "text/javascript")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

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
