#!/usr/bin/env bash
# The main job on the bundled default: installs what is missing, builds, and
# runs `tribocal simulate` on data/configs/default_bed.toml, writing
# results/default_bed/ (time series, snapshots, summary.json, bed.png).
# --resume: a run of this job that was killed or interrupted goes on from
# its checkpoint (results/default_bed/.partial) instead of starting over.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install_deps.sh
cmake --preset release > /dev/null
cmake --build --preset release -j "$(nproc)"
./build/release/apps/tribocal simulate data/configs/default_bed.toml --resume "$@"
