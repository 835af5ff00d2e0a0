#!/usr/bin/env bash
# Builds every libFuzzer target with clang-14 (ASan + UBSan, coverage on all the code they
# call) and fuzzes each for SECONDS seconds (default 60), starting from
# tests/fuzz/corpus/<dir>/. The targets are those build-fuzz/fuzz/targets.txt lists ("dir exe" a
# line, written by photorig_add_fuzz_target in tests/fuzz/CMakeLists.txt, wherever it is
# called). New crashers go to build-fuzz/crashes/; copy the interesting ones into the corpus
# as regressions. Prints "runs" per target (libFuzzer's stat::number_of_executed_units) and a
# summary table at the end; exit 1 when any target crashed. PHOTORIG_FUZZ_TARGETS="fuzzA fuzzB"
# runs only those. Leaks inside third-party libraries are suppressed by tests/fuzz/lsan.supp.
set -euo pipefail
seconds=${1:-60}
here=$(cd "$(dirname "$0")/../.." && pwd)
build="$here/build-fuzz"
flags="-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -g"
CC=clang-14 CXX=clang++-14 cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g" "-DCMAKE_C_FLAGS_RELWITHDEBINFO=-O1 -g" \
  -DPHOTORIG_BUILD_FUZZERS=ON -DPHOTORIG_BUILD_BENCH=OFF -DPHOTORIG_WERROR=OFF \
  "-DCMAKE_CXX_FLAGS=$flags" "-DCMAKE_C_FLAGS=$flags" \
  "-DPHOTORIG_MODULES=${PHOTORIG_FUZZ_MODULES:-core;rig-config;sim;capture;calibration}" >/dev/null
nice ninja -C "$build" ${PHOTORIG_FUZZ_JOBS:+-j "$PHOTORIG_FUZZ_JOBS"} fuzzers
mkdir -p "$build/crashes"
export LSAN_OPTIONS="suppressions=$here/tests/fuzz/lsan.supp:print_suppressions=0${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
summary=""
failed=0
while read -r corpus exe; do
  [ -n "$exe" ] || continue
  if [ -n "${PHOTORIG_FUZZ_TARGETS:-}" ] && [[ " $PHOTORIG_FUZZ_TARGETS " != *" $exe "* ]]; then continue; fi
  work="$build/corpus-$corpus"; mkdir -p "$work"; cp -n "$here/tests/fuzz/corpus/$corpus/"* "$work/" 2>/dev/null || true
  echo "== $exe ($seconds s, corpus $corpus)"
  log="$build/$exe.log"
  if "$build/fuzz/$exe" -max_total_time="$seconds" -print_final_stats=1 -rss_limit_mb=2048 -timeout=10 \
      -artifact_prefix="$build/crashes/$exe-" "$work" >"$log" 2>&1; then status=ok; else status=CRASH; failed=1; fi
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || echo "?")
  echo "   $status: $runs runs, coverage $cov edges (log: $log)"
  summary+="| $exe | $corpus | $runs | $cov | $status |"$'\n'
done < "$build/fuzz/targets.txt"
echo
echo "| target | corpus | runs in ${seconds} s | edges | result |"
echo "|---|---|---|---|---|"
printf "%s" "$summary"
exit $failed
