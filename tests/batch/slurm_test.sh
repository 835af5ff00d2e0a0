#!/usr/bin/env bash
# photorig batch on a real Slurm: starts a single-node cluster (tests/batch/slurm_cluster.sh),
# simulates three capture sets, submits a 3-entry batch (calibrate + fit [+ export]) as a job
# array, cancels one task mid-run, checks that `batch status` says so and that the other entries'
# outputs are complete, re-submits (only the cancelled entry runs), checks every output and that
# the materials equal a local run's, then stops the cluster.
set -euo pipefail
bin=${PHOTORIG_BIN:?PHOTORIG_BIN: folder of the built photorig}
photorig="$bin/photorig"
SLURM_WORK=$(mktemp -d /tmp/photorig-slurm.XXXXXX)
trap 'slurm_stop; rm -rf "$SLURM_WORK"' EXIT
here=$(cd "$(dirname "$0")" && pwd)
# shellcheck source=slurm_cluster.sh
. "$here/slurm_cluster.sh"
slurm_start

fail() {
  echo "FAIL: $*"
  "$photorig" batch status "$w/batch.yaml" || true
  for f in "$w"/out/*/failed.json "$w"/out/slurm/*.out; do [ -f "$f" ] && { echo "--- $f"; tail -n 15 "$f"; }; done
  slurm_logs
  exit 1
}
w="$SLURM_WORK/batch"
mkdir -p "$w"
. "$here/make_sets.sh"
make_sets "$photorig" "$w/sets" 3

steps="[calibrate, fit]"
"$photorig" --help | grep -E "^ +export " >/dev/null && steps="[calibrate, fit, export]"
cat > "$w/batch.yaml" <<YAML
format: photorig.batch/1
output: out
defaults:
  steps: $steps
  fit: {model: phong+srf, holdout: 4}
entries:
  - input: sets/s1
  - input: sets/s2
    fit: {quality: best, model: auto}   # the slow one, cancelled mid-run
  - input: sets/s3
YAML

wait_job() {  # until no task of the batch is pending or running
  local i
  for i in $(seq 1 900); do
    if ! "$photorig" batch status "$w/batch.yaml" | grep -Eq 'PENDING|RUNNING|CONFIGURING|COMPLETING'; then return 0; fi
    sleep 1
  done
  fail "the batch did not finish in 15 minutes"
}

out=$("$photorig" batch "$w/batch.yaml" --slurm --cpus-per-task 1 --time 30)
echo "$out"
job=$(echo "$out" | sed -n 's/.*submitted job array \([0-9]*\).*/\1/p')
[ -n "$job" ] || fail "no job id in: $out"
# Cancel entry 1 once it runs.
for i in $(seq 1 600); do
  st=$(squeue -h -r -j "$job" -o '%i %T' | awk -v t="${job}_1" '$1 == t {print $2}')
  [ "$st" = RUNNING ] && break
  [ -z "$st" ] && [ "$i" -gt 20 ] && fail "task ${job}_1 finished or vanished before it could be cancelled"
  sleep 0.2
done
sleep 1
scancel "${job}_1"
wait_job
"$photorig" batch status "$w/batch.yaml"
status=$("$photorig" batch status "$w/batch.yaml" --json)
echo "$status" | python3 -c '
import json, sys
s = {t["index"]: t for t in json.load(sys.stdin)}
assert s[1]["state"] in ("CANCELLED", "failed", "not run"), s[1]
for i in (0, 2):
    assert s[i]["state"] in ("COMPLETED", "done"), s[i]
' || fail "status after the cancel: $status"
[ ! -f "$w/out/s2/done.json" ] || fail "the cancelled entry has a done record"
for s in s1 s3; do
  [ -f "$w/out/$s/done.json" ] && [ -f "$w/out/$s/material.exr" ] && [ -f "$w/out/$s/calibration.json" ] \
    || fail "entry $s incomplete"
done

# Re-submit: only the cancelled entry runs.
out=$("$photorig" batch "$w/batch.yaml" --slurm --cpus-per-task 1)
echo "$out"
echo "$out" | grep -q '(1 tasks' || fail "the re-run should submit exactly the cancelled entry: $out"
wait_job
for s in s1 s2 s3; do
  [ -f "$w/out/$s/done.json" ] && [ -f "$w/out/$s/material.exr" ] && [ -f "$w/out/$s/material.report.json" ] \
    || fail "entry $s incomplete after the re-run"
  [ -z "$(ls -A "$w/out" | grep partial || true)" ] || fail "a partial folder was left"
  case "$steps" in *export*) [ -d "$w/out/$s/export" ] || fail "entry $s has no export";; esac
done
"$photorig" batch "$w/batch.yaml" --slurm | grep -q 'every entry is done' || fail "a third submission should find all done"

# The same outputs as a local run: materials byte for byte.
sed 's/^output: out/output: local/' "$w/batch.yaml" > "$w/local.yaml"
"$photorig" batch "$w/local.yaml" -j 2 --threads 1 > /dev/null
for s in s1 s2 s3; do
  cmp "$w/out/$s/material.exr" "$w/local/$s/material.exr" || fail "entry $s: the Slurm material differs from the local one"
done
echo "slurm batch: 3 entries, one cancelled and re-run, materials equal to a local run"

# A 4-tile fit of one set as Slurm jobs (globals, a 4-task array, merge), against the untiled
# streaming fit here: the same material, byte for byte.
t="$SLURM_WORK/tiled"
mkdir -p "$t"
fitargs=(--calibration "$w/out/s1/calibration.json" --model auto --holdout 4 --band-rows 16 --no-html)
"$photorig" fit "$w/sets/s1" -o "$t/streamed.exr" --stream always "${fitargs[@]}" -q --threads 1 > /dev/null
out=$("$photorig" fit "$w/sets/s1" -o "$t/tiled.exr" --tiles 4 --slurm --cpus-per-task 1 --time 20 "${fitargs[@]}")
echo "$out"
merge=$(echo "$out" | sed -n 's/.*merge job \([0-9]*\).*/\1/p')
tiles_job=$(echo "$out" | sed -n 's/.*tiles job array \([0-9]*\).*/\1/p')
[ -n "$merge" ] && [ -n "$tiles_job" ] || fail "no job ids in: $out"
for i in $(seq 1 900); do
  [ -z "$(squeue -h -j "$merge" -o %T 2>/dev/null)" ] && break
  sleep 1
done
[ -f "$t/tiled.exr" ] || { tail -n 30 "$t"/tiled.exr.slurm/*.out; fail "the tiled fit wrote no material"; }
for i in 0 1 2 3; do [ -f "$t/tiled.exr.slurm/tile-$i.out" ] || fail "no log of tile task $i"; done
cmp "$t/tiled.exr" "$t/streamed.exr" || fail "the merged material differs from the untiled streaming fit's"
python3 - "$t/tiled.report.json" <<'PY' || fail "the tiled fit's report"
import json, sys
r = json.load(open(sys.argv[1]))
assert r["tiles"]["count"] == 4, r["tiles"]
assert len(r["tiles"]["tiles"]) == 4
PY
[ ! -d "$t/tiled.exr.tiles" ] || fail "the tile folder was left after the merge"
echo "slurm tiled fit: 4 tiles as a job array between a globals and a merge job; material equal to the streaming fit"
