#!/usr/bin/env bash
# The batch runner's parallel efficiency, measured in one run (docs/benchmarks.md "Batch"):
# N simulated capture sets (calibrate + fit [+ export]), each entry run alone with the resources
# of one batch slot (-j 1 --threads T), then all together with -j J --threads T. Prints the
# sum of the single runs, the batch's wall time, and the ratio  batch / (sum / J)  (1.00 = no
# overhead; the target is <= 1.15), plus each entry's CPU, peak memory and output bytes for the
# cluster model.
#
#   bench/batch/batch_bench.sh BUILD_BIN [N=12] [J=2] [T=1]
set -euo pipefail
bin=${1:?usage: batch_bench.sh BUILD_BIN [N] [J] [T]}
n=${2:-12}
jobs=${3:-2}
threads=${4:-1}
photorig="$bin/photorig"
w=$(mktemp -d /tmp/photorig-batch-bench.XXXXXX)
trap 'rm -rf "$w"' EXIT
here=$(cd "$(dirname "$0")" && pwd)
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
