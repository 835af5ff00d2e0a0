#!/usr/bin/env bash
# photorig batch on this machine with the real executable: three simulated capture sets and
# one bad entry, -j 2; every good entry's outputs and done record, the failing entry's error,
# a re-run that skips what is done, an edited entry that runs again, and manifest errors that
# stop the batch before anything runs.
set -euo pipefail
bin=${PHOTORIG_BIN:?PHOTORIG_BIN: folder of the built photorig}
photorig="$bin/photorig"
w=$(mktemp -d /tmp/photorig-batch.XXXXXX)
trap 'rm -rf "$w"' EXIT
here=$(cd "$(dirname "$0")" && pwd)
fail() { echo "FAIL: $*"; exit 1; }
. "$here/make_sets.sh"
make_sets "$photorig" "$w/sets" 2
mkdir -p "$w/sets/broken" && echo '{"format": "photorig.capture-set/1"}' > "$w/sets/broken/capture.json"

cat > "$w/batch.yaml" <<YAML
format: photorig.batch/1
output: out
defaults:
  steps: [calibrate, fit]
  fit: {model: phong+srf}
entries:
  - input: sets/s1
  - input: sets/broken
  - input: sets/s2
    fit: {holdout: 4}
YAML
set +e
"$photorig" batch "$w/batch.yaml" -j 2 > "$w/run1.log" 2>&1
rc=$?
set -e
cat "$w/run1.log"
[ "$rc" = 1 ] || fail "a batch with a failed entry exits 1 (got $rc)"
for s in s1 s2; do
  for f in done.json calibration.json material.exr material.report.json log.txt; do
    [ -e "$w/out/$s/$f" ] || fail "entry $s: no $f"
  done
done
[ -f "$w/out/broken/failed.json" ] && [ ! -f "$w/out/broken/done.json" ] || fail "the broken entry's record"
python3 - "$w/out/batch-report.json" <<'PY' || fail "batch-report.json"
import json, sys
r = json.load(open(sys.argv[1]))
s = {e["name"]: e for e in r["entries"]}
assert r["done"] == 2 and r["failed"] == 1, r
assert s["broken"]["status"] == "failed" and "calibrate" in s["broken"]["error"], s["broken"]
assert s["s2"]["figures"]["held_out"]["samples"] > 0, s["s2"]
assert "held_out" not in s["s1"]["figures"], s["s1"]
PY

# Re-run: the done entries are skipped, the broken one is tried again.
set +e
"$photorig" batch "$w/batch.yaml" -j 2 > "$w/run2.log" 2>&1
set -e
grep -q '2 skipped' "$w/run2.log" || { cat "$w/run2.log"; fail "the re-run should skip the two done entries"; }
before=$(stat -c %Y "$w/out/s1/material.exr")

# An edited entry runs again.
sed -i 's/fit: {model: phong+srf}/fit: {model: lambert}/' "$w/batch.yaml"
sed -i '/sets\/broken/d' "$w/batch.yaml"
"$photorig" batch "$w/batch.yaml" -j 2 > "$w/run3.log" 2>&1 || { cat "$w/run3.log"; fail "run 3"; }
grep -q '2 done' "$w/run3.log" || { cat "$w/run3.log"; fail "edited entries should run again"; }
python3 -c "import json,sys; assert json.load(open('$w/out/s1/material.report.json'))['model'] == 'lambert'" \
  || fail "entry s1 was not re-fitted with the edited model"

# Manifest errors: nothing runs, the message names the entry and key.
bad() {  # bad YAML_LINE EXPECTED_TEXT
  printf 'format: photorig.batch/1\nentries:\n%s\n' "$1" > "$w/bad.yaml"
  set +e
  msg=$("$photorig" batch "$w/bad.yaml" 2>&1)
  rc=$?
  set -e
  [ "$rc" = 2 ] || fail "bad manifest ($1): exit $rc, expected 2: $msg"
  echo "$msg" | grep -qF "$2" || fail "bad manifest ($1): '$msg' does not say '$2'"
  [ ! -e "$w/batch-output" ] || fail "bad manifest ($1): something was written"
}
bad "  - input: sets/s1
    fit: {lamda: 2}" "entries[0].fit.lamda"
bad "  - input: sets/nowhere" "entries[0].input"
bad "  - input: sets/s1
    colour: red" "unknown key 'colour'"
bad "  - sets/s1
  - input: sets/s1" "entries[1].name"
bad "  - input: sets/s1
    steps: [export]" "export needs step fit"
echo "local batch: 2 entries done, 1 failed alone, re-run skipped, edit re-ran, 5 bad manifests refused"
