#!/usr/bin/env bash
# `cmake --install` into a temporary prefix: every file a user or systemd needs is there, the
# unit names the installed binaries, the completion knows the commands, the man pages open,
# and the installed `photorig demo` runs the whole pipeline.
set -euo pipefail
build=${PHOTORIG_BUILD_DIR:?PHOTORIG_BUILD_DIR: the build tree}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
prefix=$tmp/prefix
cmake --install "$build" --prefix "$prefix" >"$tmp/install.log" 2>&1 || { cat "$tmp/install.log"; exit 1; }
fail=0
need() { [ -e "$prefix/$1" ] || { echo "FAIL: $1 not installed"; fail=1; }; }
need bin/photorig
need bin/photorigd
need lib/systemd/system/photorigd.service
need lib/sysusers.d/photorig.conf
need lib/tmpfiles.d/photorig.conf
need lib/udev/rules.d/60-photorig.rules
need share/photorig/rigs/dome-24.yaml
need share/bash-completion/completions/photorig
unit=$prefix/lib/systemd/system/photorigd.service
if [ -f "$unit" ]; then
  grep -q "^ExecStart=$prefix/bin/photorigd " "$unit" || { echo "FAIL: the unit does not start $prefix/bin/photorigd"; fail=1; }
  grep -q "/usr/local/bin" "$unit" && { echo "FAIL: the unit names /usr/local/bin"; fail=1; }
  grep -q "^User=photorig" "$unit" || { echo "FAIL: the unit does not run as photorig"; fail=1; }
fi
grep -q '^u photorig' "$prefix/lib/sysusers.d/photorig.conf" || { echo "FAIL: sysusers.d makes no photorig user"; fail=1; }
comp=$prefix/share/bash-completion/completions/photorig
if [ -f "$comp" ]; then
  bash -n "$comp" || { echo "FAIL: completion script is not valid bash"; fail=1; }
  # Complete "photorig fi" and "photorig fit --mo" with the installed script.
  got=$(bash -c "source '$comp'; COMP_WORDS=(photorig fi); COMP_CWORD=1; _photorig; echo \${COMPREPLY[*]}")
  [ "$got" = "fit" ] || { echo "FAIL: 'photorig fi<TAB>' gives '$got'"; fail=1; }
  got=$(bash -c "source '$comp'; COMP_WORDS=(photorig fit --mo); COMP_CWORD=2; _photorig; echo \${COMPREPLY[*]}")
  [ "$got" = "--model" ] || { echo "FAIL: 'photorig fit --mo<TAB>' gives '$got'"; fail=1; }
fi
if command -v help2man >/dev/null; then
  for page in photorig photorig-fit photorigd; do
    f=$prefix/share/man/man1/$page.1
    [ -f "$f" ] || { echo "FAIL: man page $page.1 not installed"; fail=1; continue; }
    grep -qF -- '\-\-help' "$f" || { echo "FAIL: $page.1 has no options"; fail=1; }  # roff escapes '-'

  done
fi
"$prefix/bin/photorigd" --version | grep -q '^photorigd ' || { echo "FAIL: photorigd --version"; fail=1; }
if ! "$prefix/bin/photorig" demo --no-view -o "$tmp/demo" >"$tmp/demo.log" 2>&1; then
  tail -30 "$tmp/demo.log"
  echo "FAIL: the installed photorig demo failed"
  fail=1
fi
[ -f "$tmp/demo/index.html" ] || { echo "FAIL: the installed demo wrote no index.html"; fail=1; }
[ $fail -eq 0 ] && echo "install: $prefix complete, the installed demo ran"
exit $fail
