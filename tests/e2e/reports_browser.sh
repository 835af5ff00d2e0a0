#!/usr/bin/env bash
# Renders every report (the demo's index, the fit's page, the calibration's page, and a fit of
# a data set whose folder and output names are HTML) in headless Chromium: each page must
# load, draw its SVG plots, turn no hostile name into markup, and give a screenshot.
# Screenshots go to $PHOTORIG_SCREENSHOT_DIR (default: a folder under build/, printed).
# Skips (77) without Chromium (Debian package 'chromium', scripts/setup.sh installs it).
#   tests/e2e/reports_browser.sh [EXISTING_DEMO_DIR]
set -euo pipefail
bin=${PHOTORIG_BIN:?PHOTORIG_BIN: the folder of the built photorig}
browser=$(command -v chromium || command -v chromium-browser || true)
if [ -z "$browser" ]; then
  echo "reports_browser: chromium not installed (Debian package 'chromium'); skipping"
  exit 77
fi
tmp=$(mktemp -d)
trap '[ -n "${KEEP_TMP:-}" ] || rm -rf "$tmp"' EXIT
shots=${PHOTORIG_SCREENSHOT_DIR:-$bin/../screenshots}
mkdir -p "$shots"

demo=${1:-}
if [ -z "$demo" ]; then
  demo=$tmp/demo
  "$bin/photorig" demo --no-view -o "$demo" >"$tmp/demo.log" 2>&1 || { tail -30 "$tmp/demo.log"; exit 1; }
fi

# A fit whose data-set folder and output name are markup, with no held-out lights.
hostile='<img src=x onerror=alert(1)>'
cp -r "$demo/captures/demo" "$tmp/$hostile"
out="$tmp/out\"' onerror=\"alert(2).exr"
"$bin/photorig" fit "$tmp/$hostile" -o "$out" --model phong >"$tmp/fit.log" 2>&1 ||
  { cat "$tmp/fit.log"; exit 1; }
hostile_html="${out%.exr}.report.html"

chrome() {
  local profile
  profile=$(mktemp -d -p "$tmp")
  timeout 120 "$browser" --headless --no-sandbox --disable-gpu --disable-background-networking \
    --disable-component-update --disable-sync --no-first-run --user-data-dir="$profile" --hide-scrollbars \
    --window-size=1280,3600 "$@" 2>/dev/null
}

fail=0
check() {  # NAME PAGE
  local name=$1 page=$2
  [ -f "$page" ] || { echo "FAIL $name: $page not written"; fail=1; return; }
  local url
  url="file://$(python3 -c 'import sys, urllib.parse; print(urllib.parse.quote(sys.argv[1]))' "$page")"
  chrome --dump-dom "$url" >"$tmp/$name.dom" || true
  if ! grep -q -e '<svg' -e '\.svg"' "$tmp/$name.dom"; then echo "FAIL $name: no SVG plot in the rendered page"; fail=1; fi
  # The DOM as the browser built it: no element may carry an event handler, and no image may
  # point at "x" (a name turned into markup would).
  if ! python3 - "$tmp/$name.dom" <<'PY'
import html.parser, sys
class P(html.parser.HTMLParser):
    bad = []
    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k.startswith("on") or (tag == "img" and k == "src" and v == "x"):
                self.bad.append((tag, k, v))
p = P()
p.feed(open(sys.argv[1], encoding="utf-8").read())
if p.bad:
    print("markup from a name:", p.bad)
    sys.exit(1)
PY
  then
    echo "FAIL $name: a hostile name became markup"
    fail=1
  fi
  chrome --screenshot="$shots/$name.png" "$url" >/dev/null || true
  local size
  size=$(stat -c %s "$shots/$name.png" 2>/dev/null || echo 0)
  if [ "$size" -lt 20000 ]; then echo "FAIL $name: screenshot missing or blank ($size bytes)"; fail=1; fi
  echo "$name: $page -> $shots/$name.png ($size bytes)"
}
check demo-index "$demo/index.html"
check fit "$demo/material.report.html"
check calibration "$demo/captures/demo/calibration-report/report.html"
check fit-hostile-names "$hostile_html"
if ! grep -q '&lt;img src=x onerror=alert(1)&gt;' "$tmp/fit-hostile-names.dom"; then
  echo "FAIL fit-hostile-names: the data set's name is not shown as text"
  fail=1
fi
if ! grep -q 'No held-out lights' "$tmp/fit-hostile-names.dom"; then
  echo "FAIL fit-hostile-names: a fit without held-out lights does not say so"
  fail=1
fi
exit $fail
