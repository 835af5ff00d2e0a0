#!/usr/bin/env bash
# Builds the libFuzzer targets with clang-14 (ASan + UBSan) and fuzzes each parser for
# SECONDS seconds (default 60), starting from tests/fuzz/corpus/<target>/. New crashers are
# written to build-fuzz/crashes/; copy the interesting ones into the corpus as regressions.
set -euo pipefail
seconds=${1:-60}
here=$(cd "$(dirname "$0")/../.." && pwd)
build="$here/build-fuzz"
CC=clang-14 CXX=clang++-14 cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DPHOTORIG_BUILD_FUZZERS=ON -DPHOTORIG_BUILD_BENCH=OFF \
  "-DPHOTORIG_MODULES=core;rig-config"
ninja -C "$build" fuzzlp fuzzcapturejson fuzzcalibrationjson fuzzvectorlines fuzzrigyaml
mkdir -p "$build/crashes"
for pair in lp:fuzzlp capture_json:fuzzcapturejson calibration_json:fuzzcalibrationjson \
            vector_lines:fuzzvectorlines rig_yaml:fuzzrigyaml; do
  corpus=${pair%%:*}; exe=${pair##*:}
  work="$build/corpus-$corpus"; mkdir -p "$work"; cp -n "$here/tests/fuzz/corpus/$corpus/"* "$work/" || true
  echo "== $exe ($seconds s)"
  "$build/fuzz/$exe" -max_total_time="$seconds" -artifact_prefix="$build/crashes/$exe-" "$work" \
    || { echo "!! $exe found a crasher (see $build/crashes/)"; failed=1; }
done
# The photorigd protocol target (tests/fuzz/fuzz_daemon.cpp) needs the capture module: add it
# to this build's modules, whatever they are, and fuzz it like the others.
modules=$(sed -n 's/^PHOTORIG_MODULES:STRING=//p' "$build/CMakeCache.txt")
case ";$modules;" in *";capture;"*) ;; *) cmake -B "$build" "-DPHOTORIG_MODULES=$modules;capture" >/dev/null ;; esac
ninja -C "$build" fuzzdaemonprotocol
work="$build/corpus-daemon_protocol"; mkdir -p "$work"; cp -n "$here/tests/fuzz/corpus/daemon_protocol/"* "$work/" || true
echo "== fuzzdaemonprotocol ($seconds s)"
"$build/fuzz/fuzzdaemonprotocol" -max_total_time="$seconds" -max_len=8192 -artifact_prefix="$build/crashes/fuzzdaemonprotocol-" "$work" \
  || { echo "!! fuzzdaemonprotocol found a crasher (see $build/crashes/)"; failed=1; }
exit ${failed:-0}
