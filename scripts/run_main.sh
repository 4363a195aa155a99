#!/usr/bin/env bash
# The main job on the bundled defaults: installs what is missing, builds, then
#  1. simulates data/configs/default_bed.toml (results/default_bed/: time
#     series, snapshots, summary.json, bed.png); --resume: a run of this job
#     that was killed or interrupted goes on from its checkpoint;
#  2. calibrates: fits Delta phi at each humidity of data/tables/default_experiment.csv
#     and the Delta phi(RH) curve forms (results/fit/), then validates the fit
#     on the held-out 0.5 g mass loading (results/validate/), and exports the
#     chosen Delta phi(RH) curve with its bands (results/humidity_curve.csv);
#  3. diagnoses the table (results/diagnose/: diagnosis.txt first). The simulated
#     beds are kept in results/responses/ and reused, so a second run (or one
#     after a kill) does not simulate them again. Two threads: the table was
#     made with two, so the fit simulates the same beds.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install_deps.sh
cmake --preset release > /dev/null
cmake --build --preset release -j "$(nproc)"
tribocal=./build/release/apps/tribocal
$tribocal simulate data/configs/default_bed.toml --resume
$tribocal fit data/tables/default_experiment.csv -c data/configs/calibration_bed.toml \
  -o results/fit --cache results/responses --threads 2
$tribocal validate data/tables/default_experiment.csv -c data/configs/calibration_bed.toml \
  -o results/validate --cache results/responses --threads 2 --holdout-mass 0.5
$tribocal export results/fit -o results/humidity_curve.csv
$tribocal diagnose data/tables/default_experiment.csv -c data/configs/calibration_bed.toml \
  -o results/diagnose --cache results/responses --threads 2
