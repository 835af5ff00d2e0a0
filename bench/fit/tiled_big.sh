#!/usr/bin/env bash
# Tiled-fit benchmark (issue 20: "a tiled fit of a simulated 40 x 100 MP capture runs with
# <= 2 GiB peak RSS per task"): builds the synthetic set once (bench/fit/make_jpeg_set, 40 JPEGs
# of 12288 x 8192, ~1.5 GB under $BIG_TILED_DIR, never in the repository), then runs each stage
# of `photorig fit --tiles N` as its own process — as a cluster's tasks would run — under
# /usr/bin/time, and prints per task: wall, CPU and peak RSS (a tile decodes every image from
# the top down to its last row: JPEG rows above it are skipped by libjpeg-turbo, Huffman-decoded
# but not transformed).
#
# TILED_BIG_COMPARE=1 also runs the untiled streaming fit (`--stream always`, one process) and
# compares the two materials byte for byte.
#
#   bench/fit/tiled_big.sh [BUILD_DIR=build] [TILES=8] [extra photorig fit options...]
set -euo pipefail
BUILD=${1:-build}
TILES=${2:-8}
shift 2 || shift $# || true
DIR=${BIG_TILED_DIR:-${TMPDIR:-/tmp}/photorig_tiled_big}
if [ ! -f "$DIR/set.lp" ]; then
  "$BUILD/bench/make_jpeg_set" "$DIR" --width 12288 --height 8192 --lights 40
fi
OUT=$(mktemp -d "${TMPDIR:-/tmp}/photorig_tiled_fit.XXXXXX")
trap 'rm -rf "$OUT"' EXIT
echo "set: $(ls "$DIR"/*.jpg | wc -l) JPEGs, $(du -sh "$DIR" | cut -f1)"
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
fit=("$BUILD/bin/photorig" fit "$DIR" -o "$OUT/material.exr" --tiles "$TILES" --model phong+srf -q "$@")
printf 'task\twall_s\tcpu_s\tpeak_rss_mib\n'
run() {  # run NAME ARGS...: one task
  local name=$1
  shift
  /usr/bin/time -f '%e %U %S %M' -o "$OUT/time.txt" "${fit[@]}" "$@" > "$OUT/$name.log" 2>&1 \
    || { cat "$OUT/$name.log"; exit 1; }
  read -r wall user sys rss < "$OUT/time.txt"
  printf '%s\t%s\t%.1f\t%d\n' "$name" "$wall" "$(echo "$user + $sys" | bc -l)" "$((rss / 1024))"
}
run globals --tile-stage globals --keep-tiles
n=$(python3 -c "import json,sys; print(len(json.load(open(sys.argv[1]))['tiles']))" "$OUT/material.exr.tiles/globals.json")
for i in $(seq 0 $((n - 1))); do run "tile-$i" --tile-stage tile --tile "$i"; done
run merge --tile-stage merge --keep-tiles
echo "load after:  $(cut -d' ' -f1-3 /proc/loadavg)"
ls -la "$OUT/material.exr"
du -sh "$OUT/material.exr.tiles"
if [ "${TILED_BIG_COMPARE:-0}" = 1 ]; then
  /usr/bin/time -f '%e %U %S %M' -o "$OUT/time.txt" "$BUILD/bin/photorig" fit "$DIR" -o "$OUT/untiled.exr" \
    --stream always --model phong+srf -q "$@" > "$OUT/untiled.log" 2>&1 || { cat "$OUT/untiled.log"; exit 1; }
  read -r wall user sys rss < "$OUT/time.txt"
  printf 'untiled streaming fit\t%s\t%.1f\t%d\n' "$wall" "$(echo "$user + $sys" | bc -l)" "$((rss / 1024))"
  if cmp -s "$OUT/material.exr" "$OUT/untiled.exr"; then echo "materials: identical"; else echo "materials: DIFFER"; fi
fi
python3 - "$OUT/material.report.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
print("model:", r["model"], " held-out:", r["metrics"].get("held_out", {}).get("rel_mse"))
print("tiles:", json.dumps(r["tiles"]["tiles"]))
PY
