#!/usr/bin/env bash
# Installs the build tree BUILD_DIR into a fresh prefix, then configures,
# builds and runs the consumer of tests/install/ against it (ctest: install):
# it loads data/configs/calibration_bed.toml through the installed package.
set -euo pipefail
build_dir=$1
source_dir=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cmake --install "$build_dir" --prefix "$work/prefix" > "$work/install.log"
test -x "$work/prefix/bin/tribocal"
test -f "$work/prefix/include/tribo/calibration/diagnosis.hpp"
test -f "$work/prefix/include/tribo/dem/bed_config.hpp"
# The installed headers hold no toml++: a consumer needs none to include them.
if grep -rlE "#include *[<\"]toml" "$work/prefix/include/tribo" > /dev/null; then
  echo "an installed header includes toml++" >&2
  exit 1
fi
cmake -S "$source_dir" -B "$work/build" -DCMAKE_PREFIX_PATH="$work/prefix" -DCMAKE_BUILD_TYPE=Release > "$work/configure.log"
cmake --build "$work/build" -j 2 > "$work/build.log"
"$work/build/consumer" "$source_dir/../../data/configs/calibration_bed.toml"
