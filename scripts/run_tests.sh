#!/usr/bin/env bash
# Installs what is missing, builds (release preset) and runs the default test
# suite (labels unit + integration; the slow label is excluded).
# TRIBOCAL_PRESET=asan runs the same suite under AddressSanitizer/UBSan;
# TRIBOCAL_TEST_LABEL=slow runs the long physics runs instead.
set -euo pipefail
cd "$(dirname "$0")/.."
preset=${TRIBOCAL_PRESET:-release}
./scripts/install_deps.sh
cmake --preset "$preset" > /dev/null
cmake --build --preset "$preset" -j "$(nproc)"
if [ "${TRIBOCAL_TEST_LABEL:-}" = slow ]; then
  ctest --test-dir "build/$preset" -L slow --output-on-failure
else
  ctest --preset "$preset" -j "$(nproc)"
fi
