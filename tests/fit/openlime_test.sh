#!/usr/bin/env bash
# A real client for photorig's web export: OpenLIME (../shared/tools/openlime, GPL-3.0, served
# from its pinned copy, never copied into the project) in headless Chromium, over a local HTTP
# server on 127.0.0.1. For diligent_ball and uw gray, a PTM, an HSH and a re-projected
# phong+srf material are fitted, exported (--format web), loaded with LayerRTI, lit from three
# directions, read back from the canvas and compared with `photorig render` (mask pixels, 8-bit
# sRGB codes): mean <= 3, 99th percentile <= 12.
# Two kinds of material, told apart by the export's "projection" (export.json):
# - display-valued (projection "none"): a PTM/HSH fitted on display values — uw gray on its
#   file codes (--decode linear, what its default fit chooses), diligent_ball (16-bit linear)
#   with --working-space display (the sRGB encoding of its radiance, as relight fits; its
#   phong+srf too, re-projected below as display values onto display values). The web
#   type carries the material as it is: OpenLIME's canvas is asserted against photorig's render
#   of the float material itself (the 8-bit planes and OpenLIME's 8-bit framebuffer are the
#   whole difference; docs/formats.md "Exports").
# - re-projected (any other projection kind): a linear PTM/HSH (diligent_ball's default working
#   space) or a lobe model (phong+srf, uw gray's --model auto) is re-projected onto the web
#   type's basis in display values, which cannot follow a linear material everywhere (a
#   degree-2 polynomial of display values misses a linear PTM's shadow terminator). Its canvas
#   is asserted against photorig's render of the float projection (`export --write-projection`,
#   what the export reports as the projection error: the planes and the framebuffer alone);
#   against the float material a PTM/HSH's mean is asserted, its p99 and a lobe model's figures
#   reported (all asserted with PHOTORIG_OPENLIME_STRICT=1).
# Every case is also asserted against photorig's render of the export's own bytes (the client
# check). Each case saves its screenshots and |difference| x 8 images (PHOTORIG_OPENLIME_KEEP).
# A `brdf` export of diligent_ball's phong+srf is also shown with LayerBRDF;
# a `--tiles deepzoom` export of uw gray's PTM is shown with the deepzoom layout (same bounds).
# Every case fails when the page errs or its canvas stays black.
# Skips (77) when chromium, python3, OpenLIME or the data are absent.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
src=$(cd "$here/../.." && pwd)
bin=${PHOTORIG_BIN:-$src/build/bin}
data=${PHOTORIG_DATA:-$src/../shared/data}
openlime=${PHOTORIG_OPENLIME:-$src/../shared/tools/openlime/src}
chromium=$(command -v chromium || command -v chromium-browser || true)

skip() { echo "SKIP: $*"; exit 77; }
[ -n "$chromium" ] || skip "chromium not installed (scripts/setup.sh installs it)"
command -v python3 >/dev/null || skip "python3 not installed"
[ -f "$openlime/LayerRTI.js" ] || skip "OpenLIME not found at $openlime"
[ -x "$bin/photorig" ] || { echo "FAIL: $bin/photorig not built"; exit 1; }

# PHOTORIG_OPENLIME_EXPORT_ARGS adds options to the export (e.g. "--quality 100").
# PHOTORIG_OPENLIME_KEEP=DIR keeps the cases' files (screenshots openlime_K.png, renders,
# console log) in DIR; PHOTORIG_OPENLIME_CASES="gray_ptm ..." runs only those cases.
work=${PHOTORIG_OPENLIME_KEEP:-$(mktemp -d)}
mkdir -p "$work"
rm -rf "$work/fits"
server_pid=""
cleanup() {
  [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null || true
  [ -n "${PHOTORIG_OPENLIME_KEEP:-}" ] || rm -rf "$work"
}
trap cleanup EXIT

# Three of the data set's own lights (indices n/6, n/2, 5n/6 of info.json's list): inside the
# dome the fit saw (outside it the polynomials extrapolate, and no export can follow them).
# PHOTORIG_OPENLIME_SRGB=simplified uses OpenLIME's default transfer pow(x, 2.2) instead of
# IEC 61966-2-1 (page.html).
srgb=${PHOTORIG_OPENLIME_SRGB:-iec}
shots=0
[ -n "${PHOTORIG_OPENLIME_KEEP:-}" ] && shots=1
mean_max=3
p99_max=12
failures=0
ran=0

run_case() {  # NAME DATASET MODEL [--reproject] [web|brdf]  (fit options: $fit_args)
  local name=$1 set=$2 model=$3 extra=${4:-} kind=${5:-web}
  local dir=$work/$name
  if [ -n "${PHOTORIG_OPENLIME_CASES:-}" ] && [[ " $PHOTORIG_OPENLIME_CASES " != *" $name "* ]]; then return; fi
  rm -rf "$dir"
  mkdir -p "$dir"
  local t_case=$SECONDS
  # One fit per data set and model (the brdf case reuses the phong+srf one).
  local decode_tag=${fit_args//[^a-z]/}
  local fit=$work/fits/$(basename "$set")-${model/+/_}${decode_tag:+-$decode_tag}.exr
  if [ ! -f "$fit" ]; then
    mkdir -p "$work/fits"
    # shellcheck disable=SC2086
    "$bin/photorig" fit "$set" --model "$model" $fit_args --quality fast --no-html -o "$fit" >/dev/null
  fi
  ln -s "$fit" "$dir/m.exr"
  ln -s "${fit%.exr}.report.json" "$dir/m.report.json"
  local mask_url=export/mask.png layout=image
  [[ "$extra" == *deepzoom* ]] && layout=deepzoom
  if [ "$kind" = brdf ]; then
    # LayerBRDF's maps; the web export of the same material gives the lights, size and mask.
    "$bin/photorig" export "$dir/m.exr" --format brdf -o "$dir/site/export" --json >"$dir/brdf.json" 2>"$dir/export.log"
    local web_case=$work/$(basename "$set")_phongsrf
    mkdir -p "$dir/site"
    if [ -f "$web_case/site/export/info.json" ]; then
      ln -s "$web_case/site/export" "$dir/site/web"
      cp "$web_case/export.json" "$dir/export.json"
    else
      "$bin/photorig" export "$dir/m.exr" --format web --reproject -o "$dir/site/web" --json >"$dir/export.json" 2>>"$dir/export.log"
    fi
    mask_url=web/mask.png
  else
    # shellcheck disable=SC2086
    "$bin/photorig" export "$dir/m.exr" --format web $extra ${PHOTORIG_OPENLIME_EXPORT_ARGS:-} -o "$dir/site/export" \
      --write-projection "$dir/projection.exr" --json >"$dir/export.json" 2>"$dir/export.log"
  fi
  local info=$dir/site/export/info.json
  [ "$kind" = brdf ] && info=$dir/site/web/info.json
  ln -s "$openlime" "$dir/site/openlime"
  cp "$here/openlime/page.html" "$dir/site/index.html"
  local w h lights refs="["
  lights=$(python3 -c "import json
l = json.load(open('$info'))['lights']; n = len(l) // 3
print(json.dumps([[round(l[3 * i], 4), round(l[3 * i + 1], 4)] for i in (n // 6, n // 2, 5 * n // 6)]))")
  w=$(python3 -c "import json;print(json.load(open('$info'))['width'])")
  h=$(python3 -c "import json;print(json.load(open('$info'))['height'])")
  local k=0
  for l in $(python3 -c "import json,math
for x,y in json.loads('$lights'): print('%g,%g,%.9g' % (x, y, math.sqrt(1-x*x-y*y)))"); do
    "$bin/photorig" render "$dir/m.exr" --light "$l" -o "$dir/site/float_$k.png" >/dev/null 2>&1
    sep=""; [ $k -gt 0 ] && sep=","
    if [ "$kind" = brdf ]; then
      refs+="$sep[\"float_$k.png\"]"  # photorig reads no brdf export back
    else
      "$bin/photorig" render "$dir/site/export" --light "$l" -o "$dir/site/export_$k.png" >/dev/null 2>&1
      # The float display material (the projection before the 8-bit planes): OpenLIME against
      # it isolates the planes (and OpenLIME's framebuffer) from the projection.
      "$bin/photorig" render "$dir/projection.exr" --light "$l" -o "$dir/site/proj_$k.png" >/dev/null 2>&1
      refs+="$sep[\"float_$k.png\",\"export_$k.png\",\"proj_$k.png\"]"
    fi
    k=$((k + 1))
  done
  refs+="]"
  python3 "$here/openlime/server.py" "$dir/site" "$dir/port" "$dir/result.json" &
  server_pid=$!
  for _ in $(seq 100); do [ -f "$dir/port" ] && break; sleep 0.1; done
  local port
  port=$(cat "$dir/port")
  local url
  url="http://127.0.0.1:$port/index.html?w=$w&h=$h&srgb=$srgb&shots=$shots&kind=$kind&layout=$layout&mask=$mask_url&lights=$(python3 -c "import urllib.parse;print(urllib.parse.quote('$lights'))")&refs=$(python3 -c "import urllib.parse;print(urllib.parse.quote('$refs'))")"
  local t0=$SECONDS
  # Real time (a --virtual-time-budget run ends before the page's read-back is done): the page
  # posts its result and the browser is stopped; 60 s bound a hung page.
  timeout 60 "$chromium" --headless --no-sandbox --disable-gpu --use-gl=angle --use-angle=swiftshader \
    --enable-unsafe-swiftshader --disable-background-networking --disable-component-update --disable-sync \
    --no-first-run --user-data-dir="$dir/profile" --force-device-scale-factor=1 --window-size="$w,$h" \
    --remote-debugging-port=0 "$url" >"$dir/chromium.log" 2>&1 &
  local chrome_pid=$!
  for _ in $(seq 600); do [ -f "$dir/result.json" ] && break; sleep 0.1; done
  kill "$chrome_pid" 2>/dev/null || true
  wait "$chrome_pid" 2>/dev/null || true
  echo "$name: page $((SECONDS - t0)) s, case $((SECONDS - t_case)) s" >"$dir/timing"
  kill "$server_pid" 2>/dev/null || true
  wait "$server_pid" 2>/dev/null || true
  server_pid=""
  if [ ! -f "$dir/result.json" ]; then
    echo "FAIL $name: no result from the page (chromium log tail below)"
    tail -5 "$dir/chromium.log"
    failures=$((failures + 1))
    return
  fi
  ran=$((ran + 1))
  python3 - "$name" "$dir/result.json" "$dir/export.json" "$mean_max" "$p99_max" "${PHOTORIG_OPENLIME_STRICT:-0}" "$(cat "$dir/timing")" <<'PY' || failures=$((failures + 1))
import json, sys
name, result, export, mean_max, p99_max = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]), float(sys.argv[5])
strict, timing = sys.argv[6] == "1", sys.argv[7]
r = json.load(open(result))
if "error" in r:
    print("FAIL %s: page error: %s" % (name, r["error"])); sys.exit(1)
e = json.load(open(export))
ok = True
for entry in r["results"]:
    for ref, s in entry["refs"].items():
        kind = "float" if ref.startswith("float") else ("projection" if ref.startswith("proj") else "export")
        within = s["mean"] <= mean_max and s["p99"] <= p99_max
        # Asserted: the export's own bytes decoded by photorig (the client check); the float
        # projection (what the web type carries, before the 8-bit planes); the float material
        # when the export carries it without projection (display-valued) or with STRICT=1.
        # A re-projected PTM/HSH against its float original: its mean is asserted, its p99
        # reported ("short" when over); a re-projected lobe model and LayerBRDF: reported.
        display_valued = e["projection"]["kind"].startswith("none")
        if kind != "float" or display_valued or strict:
            asserted = not within
        elif "phongsrf" in name or "auto" in name:
            asserted = False
        else:
            asserted = s["mean"] > mean_max
        verdict = "ok" if within else ("FAIL" if asserted else "short")
        if verdict == "FAIL":
            ok = False
        print("%s %s light %s vs photorig render of the %s material: mean %.2f p99 %d max %d /255 over %d (%s)" % (
            verdict, name, entry["light"], kind, s["mean"], s["p99"], s["max"], s["n"], kind))
    if "photorig_export_vs_float" in entry:
        s = entry["photorig_export_vs_float"]
        print("   %s light %s photorig render, export vs float material: mean %.2f p99 %d max %d /255" % (
            name, entry["light"], s["mean"], s["p99"], s["max"]))
    if "photorig_projection_vs_float" in entry:
        s = entry["photorig_projection_vs_float"]
        print("   %s light %s photorig render, float projection vs float material: mean %.2f p99 %d max %d /255" % (
            name, entry["light"], s["mean"], s["p99"], s["max"]))
print("   %s export: loss %.3f dB, PSNR %.2f dB vs float, projection PSNR %.2f dB, quality %d" % (
    name, e["fidelity"]["loss_db"], e["fidelity"]["vs_float"]["psnr_db"], e["projection"]["fidelity"]["psnr_db"],
    e["fidelity"]["jpeg_quality"]))
print("   " + timing)
sys.exit(0 if ok else 1)
PY
}

for set in diligent_ball uw_psm_chrome/gray; do
  [ -d "$data/$set" ] || { echo "no data set $data/$set"; continue; }
  tag=$(basename "$set")
  # Each set in its default working space: uw gray's 8-bit untagged PNGs are fitted on their
  # codes (--decode linear, what `--model auto` chooses there: docs/model-selection.md), which
  # makes them display-valued materials (docs/formats.md "Encoding"); PHOTORIG_OPENLIME_GRAY_DECODE
  # =srgb fits them sRGB-decoded instead. diligent_ball is 16-bit linear.
  fit_args=""
  [ "$tag" = gray ] && fit_args="--decode ${PHOTORIG_OPENLIME_GRAY_DECODE:-linear}"
  # The set's default fit (--model auto), re-projected: a multi-phong+srf on uw gray.
  [ "$tag" = gray ] && fit_args="" run_case "${tag}_auto" "$data/$set" auto --reproject
  run_case "${tag}_ptm" "$data/$set" ptm
  run_case "${tag}_hsh3" "$data/$set" hsh3
  # diligent_ball fitted on display values (--working-space display): the web type maps directly.
  [ "$tag" = diligent_ball ] && fit_args="--working-space display" run_case "${tag}_ptm_display" "$data/$set" ptm
  [ "$tag" = diligent_ball ] && fit_args="--working-space display" run_case "${tag}_hsh3_display" "$data/$set" hsh3
  run_case "${tag}_phongsrf" "$data/$set" phong+srf --reproject
  # ... and its phong+srf on display values: re-projected display onto display values.
  [ "$tag" = diligent_ball ] &&
    fit_args="--working-space display" run_case "${tag}_phongsrf_display" "$data/$set" phong+srf --reproject
  # LayerBRDF (OpenLIME's Ward lobe, kd/π) on the `brdf` maps: one set, reported only (the
  # lobe differs from photorig's Blinn-Phong, docs/formats.md "maps/brdf").
  [ "$tag" = diligent_ball ] && run_case "${tag}_phongsrf_brdf" "$data/$set" phong+srf "" brdf
  # --tiles deepzoom in OpenLIME's deepzoom layout (the same bound as the image layout).
  [ "$tag" = gray ] && run_case "${tag}_ptm_deepzoom" "$data/$set" ptm "--tiles deepzoom"
done
[ "$ran" -gt 0 ] || [ "$failures" -gt 0 ] || skip "no data set found under $data"
echo "openlime client test: $ran cases, $failures failed"
[ "$failures" -eq 0 ]
