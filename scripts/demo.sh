#!/usr/bin/env bash
# Runs the most complete pipeline this build has, on the bundled default rig (no hardware):
# `photorig demo` — simulate → photorigd replay capture → calibrate → fit → report.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
exec "$here/build/bin/photorig" demo -o "${1:-$here/demo-out}"
