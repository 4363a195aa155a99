#!/usr/bin/env bash
# Regenerates the concealed-effect tables of data/concealed/ with the coupled
# DEM (`tribocal synthesize`), each from its config under
# tests/data/concealed/ (the bundled calibration bed plus the mechanisms it
# hides). The tables keep no trace of their settings: the comment lines that
# synthesize writes (its command, which names the config) are replaced by one
# neutral line, and the answer keys stay under tests/data/concealed/, read
# only by the tests. No table shares the packing of the bed that diagnoses
# it (each config's own insertion seed; the diagnosing configs use seed 1),
# some are made at another thread count (1) than the diagnosis's (2), and
# c12 is made on data/configs/other_bed.toml's bed (another particle size
# and vibration) and diagnosed with that config.
# Usage: scripts/make_concealed.sh [NAME ...]   (default: every table)
set -euo pipefail
cd "$(dirname "$0")/.."
tribocal=./build/release/apps/tribocal
keys=tests/data/concealed
cache=results/concealed_runs

# name | humidities | mass loadings | times | relative noise | noise seed | noise floor (uC/kg) | threads
# (The initial-charge tables cross q/m = 0, where a relative noise alone
# would claim a precision no electrometer has: their floor is 0.2 uC/kg.)
tables=(
  "c01|10,30,50,70,90|0.25,0.5,1|10,20,30,40,50|0.03|101|0.05|2"
  "c02|30,60,90|0.25,0.5,1|10,20,30,40,50|0.02|102|0.05|1"
  "c03|10,50,90|0.25,0.5,1|10,20,30,40,50|0.02|103|0.05|2"
  "c04|10,50,90|0.25,0.5,1|10,20,30,40,50|0.03|104|0.05|2"
  "c05|10,50,90|0.1,0.25,0.5|5,10,20,30,40,50|0.03|105|0.2|1"
  "c06|10,50,90|0.25,0.5,1|10,20,30,40,50|0.03|106|0.05|2"
  "c07|10,50,90|0.25,0.5,1|10,20,30,40,50|0.015|107|0.05|2"
  "c08|10,50,90|0.25,0.5,1|10,20,30,40,50|0.03|108|0.05|2"
  "c09|20,50,80|0.25,0.5,1|10,20,30,40,50|0.03|109|0.05|1"
  "c10|10,50,90|0.1,0.25,0.5|5,10,20,30,40,50|0.03|110|0.2|2"
  "c11|10,50,90|0.25,0.5,1|10,20,30,40,50|0.03|111|0.05|2"
  "c12|20,50,80|0.3,0.6,1|8,16,24,32,40,48|0.03|112|0.05|2"
)

for row in "${tables[@]}"; do
  IFS='|' read -r name rh mass time noise seed floor threads <<<"$row"
  if [[ $# -gt 0 && ! " $* " =~ " $name " ]]; then continue; fi
  tmp=$(mktemp)
  $tribocal synthesize -c "$keys/$name.toml" --rh "$rh" --mass "$mass" --time "$time" \
    --noise "$noise" --noise-floor "$floor" --seed "$seed" --threads "$threads" --cache "$cache/$name" \
    -o "$tmp" --answer-key "$keys/${name}_delta_phi.json" --quiet
  { echo "# Synthetic: made by the full simulator (scripts/make_concealed.sh), not measured; its settings are kept apart."
    grep -v '^#' "$tmp"; } > "data/concealed/$name.csv"
  rm -f "$tmp"
  echo "data/concealed/$name.csv"
done
