#!/usr/bin/env bash
# Builds photorig (Release, into build/) and runs the whole test suite with CTest.
# Tests that need absent data or hardware report "skipped" (exit code 77), never "passed".
#
#   scripts/test.sh               everything
#   scripts/test.sh -R fit/       one module (extra arguments go to ctest)
#
# Environment: PHOTORIG_DATA (real data sets; default ../shared/data beside the checkout),
# JOBS (parallel build and test jobs; default: number of cores), CI=true (warnings are errors).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
jobs=${JOBS:-$(nproc)}
werror=OFF
[ "${CI:-}" = "true" ] && werror=ON
generator=()
command -v ninja >/dev/null && generator=(-G Ninja)
if [ ! -f "$here/build/CMakeCache.txt" ]; then
  cmake -S "$here" -B "$here/build" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release -DPHOTORIG_WERROR=$werror
else
  cmake "$here/build" -DPHOTORIG_WERROR=$werror >/dev/null
fi
cmake --build "$here/build" -j "$jobs"
cd "$here/build"
ctest --output-on-failure -j "$jobs" "$@"
