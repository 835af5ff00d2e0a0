#!/usr/bin/env bash
# The batch runner's parallel efficiency, measured in one run (docs/benchmarks.md "Batch"):
# N simulated capture sets (calibrate + fit [+ export]), each entry run alone with the resources
# of one batch slot (-j 1 --threads T), then all together with -j J --threads T. Prints the
# sum of the single runs, the batch's wall time, and the ratio  batch / (sum / J)  (1.00 = no
# overhead; the target is <= 1.15), plus each entry's CPU, peak memory and output bytes for the
# cluster model.
#
# With BATCH_BENCH_SLURM=1 the same batch then runs on a single-node Slurm cluster started here
# (tests/batch/slurm_cluster.sh) and its materials are compared with the local batch's, byte
# for byte; the Slurm wall time (submission to the last task's end) is printed too.
#
#   bench/batch/batch_bench.sh BUILD_BIN [N=12] [J=2] [T=1]
set -euo pipefail
bin=${1:?usage: batch_bench.sh BUILD_BIN [N] [J] [T]}
n=${2:-12}
jobs=${3:-2}
threads=${4:-1}
photorig="$bin/photorig"
w=$(mktemp -d /tmp/photorig-batch-bench.XXXXXX)
here=$(cd "$(dirname "$0")" && pwd)
if [ "${BATCH_BENCH_SLURM:-0}" = 1 ]; then
  SLURM_WORK="$w/slurm-cluster"
  mkdir -p "$SLURM_WORK"
  trap 'slurm_stop; rm -rf "$w"' EXIT
  # shellcheck source=../../tests/batch/slurm_cluster.sh
  . "$here/../../tests/batch/slurm_cluster.sh"
else
  trap 'rm -rf "$w"' EXIT
fi
. "$here/../../tests/batch/make_sets.sh"
echo "simulating $n capture sets ..." >&2
make_sets "$photorig" "$w/sets" "$n"
steps="[calibrate, fit]"
"$photorig" --help | grep -E "^ +export " >/dev/null && steps="[calibrate, fit, export]"
{
  printf 'format: photorig.batch/1\noutput: OUT\ndefaults:\n  steps: %s\n  fit: {holdout: 4}\nentries:\n' "$steps"
  for i in $(seq 1 "$n"); do printf '  - sets/s%d\n' "$i"; done
} > "$w/template.yaml"

now() { date +%s.%N; }
sum=0
: > "$w/entries.tsv"
for i in $(seq 1 "$n"); do
  sed "s/^output: OUT/output: single/" "$w/template.yaml" | awk -v keep="s$i" '!/^  - sets\// || $0 ~ "sets/" keep "$"' \
    > "$w/single.yaml"
  t0=$(now)
  /usr/bin/time -f '%U %S %M' -o "$w/time.txt" "$photorig" batch "$w/single.yaml" -j 1 --threads "$threads" > /dev/null
  t1=$(now)
  read -r user sys rss_kib < "$w/time.txt"
  bytes=$(du -sb "$w/single/s$i" | cut -f1)
  inbytes=$(du -sb "$w/sets/s$i" | cut -f1)
  dt=$(echo "$t1 - $t0" | bc -l)
  sum=$(echo "$sum + $dt" | bc -l)
  printf 's%d\t%.2f\t%.2f\t%d\t%d\t%d\n' "$i" "$dt" "$(echo "$user + $sys" | bc -l)" "$((rss_kib / 1024))" "$inbytes" "$bytes" >> "$w/entries.tsv"
done
sed "s/^output: OUT/output: batch/" "$w/template.yaml" > "$w/batch.yaml"
t0=$(now)
"$photorig" batch "$w/batch.yaml" -j "$jobs" --threads "$threads" > /dev/null
t1=$(now)
batch=$(echo "$t1 - $t0" | bc -l)
echo "entry	wall_s	cpu_s	peak_rss_mib	input_bytes	output_bytes"
cat "$w/entries.tsv"
printf 'single runs: sum %.1f s; batch -j %d: %.1f s; ratio batch / (sum / %d) = %.3f (target <= 1.15)\n' \
  "$sum" "$jobs" "$batch" "$jobs" "$(echo "$batch / ($sum / $jobs)" | bc -l)"

if [ "${BATCH_BENCH_SLURM:-0}" = 1 ]; then
  slurm_start
  sed "s/^output: OUT/output: slurm/" "$w/template.yaml" > "$w/slurm.yaml"
  t0=$(now)
  "$photorig" batch "$w/slurm.yaml" --slurm --cpus-per-task "$threads" > /dev/null
  for i in $(seq 1 3600); do
    "$photorig" batch status "$w/slurm.yaml" | grep -Eq 'PENDING|RUNNING|CONFIGURING|COMPLETING' || break
    sleep 1
  done
  t1=$(now)
  same=0
  for i in $(seq 1 "$n"); do
    [ -f "$w/slurm/s$i/done.json" ] || { echo "slurm: entry s$i not done"; continue; }
    cmp -s "$w/slurm/s$i/material.exr" "$w/batch/s$i/material.exr" && same=$((same + 1))
  done
  printf 'slurm (1 node, %d CPUs): %.1f s from submission to the last task; %d of %d materials equal to the local batch'"'"'s\n' \
    "$(nproc)" "$(echo "$t1 - $t0" | bc -l)" "$same" "$n"
fi
