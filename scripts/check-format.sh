#!/usr/bin/env bash
# Fails (exit 1) when a tracked C++ file differs from what .clang-format makes of it, and names
# the files. CTest runs it as style/clang-format, so scripts/test.sh (and CI) fail on unformatted
# code. Fix with:  scripts/check-format.sh --fix
set -euo pipefail
cd "$(dirname "$0")/.."
fmt=$(command -v clang-format-14 || command -v clang-format || true)
if [ -z "$fmt" ]; then
  echo "check-format: clang-format not installed (Debian package clang-format-14)" >&2
  exit 77
fi
mapfile -t files < <(git ls-files '*.cpp' '*.h' '*.cc' 2>/dev/null || find core fit viewer cli capture calibration sim rig-config tests bench -name '*.cpp' -o -name '*.h')
if [ "${1:-}" = "--fix" ]; then
  "$fmt" -i "${files[@]}"
  exit 0
fi
bad=()
for f in "${files[@]}"; do
  [ -f "$f" ] || continue
  if ! "$fmt" --dry-run -Werror "$f" >/dev/null 2>&1; then bad+=("$f"); fi
done
if ((${#bad[@]})); then
  echo "check-format: ${#bad[@]} file(s) not formatted by .clang-format (run scripts/check-format.sh --fix):" >&2
  printf '  %s\n' "${bad[@]}" >&2
  exit 1
fi
echo "check-format: ${#files[@]} files formatted"
