#!/usr/bin/env bash
# Installs the Debian packages tribocal needs to build, test and plot.
# Only what is missing is installed; running it twice is harmless.
set -euo pipefail

packages=(
  build-essential cmake pkg-config
  libeigen3-dev libceres-dev libnlopt-cxx-dev libhdf5-dev libgtest-dev
  libcli11-dev libtomlplusplus-dev nlohmann-json3-dev libfmt-dev
  libopenmpi-dev openmpi-bin gnuplot-nox
)
# The benchmark also runs the peer code; it is installed only on request.
if [ "${TRIBOCAL_WITH_PEERS:-0}" = 1 ]; then
  packages+=(liggghts python3)
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all ${#packages[@]} packages present"
  exit 0
fi

sudo_cmd=()
[ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
export DEBIAN_FRONTEND=noninteractive
echo "install_deps: installing ${missing[*]}"
# On a new machine the package lists may be empty: refresh them first.
"${sudo_cmd[@]}" apt-get update -q
"${sudo_cmd[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
