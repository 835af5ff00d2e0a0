#!/usr/bin/env bash
# Streaming-fit benchmark (issue 3: "41 JPEGs of 4608x2592: under 1 GiB peak memory and under
# 8 s wall"). Builds the synthetic set once (bench/fit/make_jpeg_set, ~2.5 GB of JPEGs under
# $BIG_JPEG_DIR, never in the repository), then runs `photorig fit` on it under
# /usr/bin/time -v and prints wall, CPU, peak RSS and the load average around the run.
#
#   bench/fit/big_jpeg.sh [BUILD_DIR] [extra photorig fit options...]
#   BIG_JPEG_DIR=/tmp/photorig_big_jpeg (default)
set -euo pipefail
BUILD=${1:-build}
shift || true
DIR=${BIG_JPEG_DIR:-${TMPDIR:-/tmp}/photorig_big_jpeg}
if [ ! -f "$DIR/set.lp" ]; then
  "$BUILD/bench/make_jpeg_set" "$DIR"
fi
OUT=$(mktemp -d "${TMPDIR:-/tmp}/photorig_big_fit.XXXXXX")
trap 'rm -rf "$OUT"' EXIT
echo "set: $(ls "$DIR"/*.jpg | wc -l) JPEGs, $(du -sh "$DIR" | cut -f1)"
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
/usr/bin/time -v "$BUILD/bin/photorig" fit "$DIR" -o "$OUT/material.exr" --model phong+srf "$@" \
  > "$OUT/stdout.txt" 2> "$OUT/time.txt" || { cat "$OUT/stdout.txt" "$OUT/time.txt"; exit 1; }
echo "load after:  $(cut -d' ' -f1-3 /proc/loadavg)"
cat "$OUT/stdout.txt"
grep -E "Elapsed \(wall|User time|System time|Maximum resident|Percent of CPU" "$OUT/time.txt"
python3 - "$OUT/material.report.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
t = r["timings_s"]
print("stages (s):", ", ".join(f"{k} {v:.2f}" for k, v in t.items()))
if "streaming" in r:
    print("streaming:", json.dumps({k: v for k, v in r["streaming"].items() if k != "reason"}))
PY
ls -la "$OUT/material.exr"
