#!/usr/bin/env bash
# Lists the functions of product code (every tracked .cpp and .h outside tests/ and bench/)
# longer than a limit (default 150 lines, signature to closing brace), longest first:
#   scripts/long-functions.sh [--max N] [--allow FILE]
# It reads the code as .clang-format leaves it (Google style: a function's definition starts and
# its closing brace stands at column 0; namespaces are not indented), so it needs no compiler;
# functions defined inside a class body are not seen. With --allow FILE (lines "path function",
# '#' comments), the functions listed there are reported as allowed and only the others fail:
# exit 1 when any is over the limit and not allowed. CTest runs it as style/long-functions.
set -euo pipefail
cd "$(dirname "$0")/.."
max=150
allow=""
while (($#)); do
  case "$1" in
    --max) max="$2"; shift 2 ;;
    --allow) allow="$2"; shift 2 ;;
    *) echo "usage: $0 [--max N] [--allow FILE]" >&2; exit 2 ;;
  esac
done
mapfile -t files < <(git ls-files '*.cpp' '*.h' 2>/dev/null | grep -v -E '^(tests|bench)/' ||
                     find . \( -name '*.cpp' -o -name '*.h' \) -not -path './tests/*' -not -path './bench/*' -not -path './build*')
long=$(awk -v max="$max" '
  FNR == 1 { sig = 0; body = 0 }
  body {
    if ($0 == "}") {
      n = FNR - sig + 1
      if (n > max) printf "%d %s %s\n", n, FILENAME, name
      body = 0; sig = 0
    }
    next
  }
  # A definition starts at column 0 with a name (not a namespace, type, alias or directive).
  !sig && /^[A-Za-z_~]/ && !/^(namespace|struct|class|enum|union|using|typedef|template|extern|static_assert)\>/ && !/;[[:space:]]*$/ {
    sig = FNR; text = ""
  }
  sig {
    text = text " " $0
    if ($0 ~ /;[[:space:]]*(\/\/.*)?$/ && $0 !~ /\{[[:space:]]*$/) { sig = 0; next }  # a declaration
    if ($0 ~ /\{[[:space:]]*$/) {
      if (text !~ /\(/ || text ~ /=[[:space:]]*\{[[:space:]]*$/) { sig = 0; next }  # data, not a function
      s = text; sub(/\(.*/, "", s); k = split(s, w, /[[:space:]*&]+/); name = w[k]
      body = 1
    }
  }
' "${files[@]}" | sort -rn)
status=0
while read -r n file name; do
  [ -n "${n:-}" ] || continue
  if [ -n "$allow" ] && grep -v '^#' "$allow" | grep -q -x -F "$file $name"; then
    echo "$n lines: $file $name (allowed: $allow)"
  else
    echo "$n lines: $file $name"
    status=1
  fi
done <<< "$long"
[ "$status" = 0 ] && echo "long-functions: no function over $max lines in product code outside the allow-list"
exit "$status"
