#!/usr/bin/env bash
# Installs every Debian package photorig needs (the only place that lists them),
# then configures and builds. Idempotent and non-interactive; run as root on Debian 12.
#
#   scripts/setup.sh            install + build (Release, into build/)
#   scripts/setup.sh --no-build install only
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev libopencv-dev libapriltag-dev libgpiod-dev libv4l-dev
  libceres-dev libopenimageio-dev openimageio-tools libglfw3-dev libepoxy-dev
  libyaml-cpp-dev nlohmann-json3-dev libcli11-dev libjpeg-dev libpng-dev libopenexr-dev libdeflate-dev
  libvips-dev chromium
  libgtest-dev libgmock-dev libbenchmark-dev
  clang-14 libfuzzer-14-dev clang-format-14 ccache
  xvfb xauth libgl1-mesa-dri libegl-dev libegl-mesa0
  chromium help2man slurm-wlm munge python3
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -q
  $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
else
  echo "setup: all packages present"
fi

[ "${1:-}" = "--no-build" ] && exit 0

here=$(cd "$(dirname "$0")/.." && pwd)
cmake -S "$here" -B "$here/build" -G Ninja -DCMAKE_BUILD_TYPE=Release ${PHOTORIG_CMAKE_ARGS:-}
cmake --build "$here/build" -j "$(nproc)"
