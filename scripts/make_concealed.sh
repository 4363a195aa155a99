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
# and vibration) and diagnosed with that config. c13-c15 change the bed's
# mechanics instead of its charging: a particle-wall restitution that falls
# with humidity (one synthesize run per humidity, each with its own value,
# the rows and answer keys then merged), friction 1.5 times the config's,
# and liquid bridges at the glass above 61 % RH.
# Usage: scripts/make_concealed.sh [NAME ...]   (default: every table)
# Another noise draw of the same clean series (scripts/concealed_draws.sh):
# NOISE_DRAW=d (noise seed + 1000 d) CONCEALED_OUT=dir (the tables there,
# their Delta phi keys beside them, the answer keys untouched).
set -euo pipefail
cd "$(dirname "$0")/.."
tribocal=${TRIBOCAL:-./build/release/apps/tribocal}
keys=tests/data/concealed
cache=results/concealed_runs
out_dir=${CONCEALED_OUT:-data/concealed}
draw=${NOISE_DRAW:-0}
phi_keys=$keys
if [[ "$out_dir" != data/concealed ]]; then phi_keys=$out_dir; fi
mkdir -p "$out_dir"

# name | humidities | mass loadings | times | relative noise | noise seed | noise floor (uC/kg) | threads
#   [| per-humidity override: [table] key = value at each humidity, comma-separated]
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
  "c13|10,30,50,70,90|0.25,0.5,1|10,20,30,40,50|0.02|113|0.05|1|contact.particle_wall restitution 0.85,0.7625,0.675,0.5875,0.5"
  "c14|10,30,50,70,90|0.25,0.5,1|10,20,30,40,50|0.02|114|0.05|2"
  "c15|20,40,60,75,90|0.25,0.5,1|10,20,30,40,50|0.02|115|0.05|2"
)

# The config $1 with key $3 of table [$2] set to $4.
with_value() {
  awk -v table="[$2]" -v key="$3" -v value="$4" '
    /^\[/ { inside = ($0 == table) }
    inside && $1 == key { print key " = " value; next }
    { print }' "$1"
}

for row in "${tables[@]}"; do
  IFS='|' read -r name rh mass time noise seed floor threads override <<<"$row"
  if [[ $# -gt 0 && ! " $* " =~ " $name " ]]; then continue; fi
  seed=$((seed + 1000 * draw))
  if [ -n "${override:-}" ]; then
    read -r table key values <<<"$override"
    IFS=',' read -r -a rhs <<<"$rh"
    IFS=',' read -r -a vals <<<"$values"
    work=$(mktemp -d)
    for k in "${!rhs[@]}"; do
      with_value "$keys/$name.toml" "$table" "$key" "${vals[$k]}" > "$work/$name.toml"
      $tribocal synthesize -c "$work/$name.toml" --rh "${rhs[$k]}" --mass "$mass" --time "$time" \
        --noise "$noise" --noise-floor "$floor" --seed "$((seed * 10 + k))" --threads "$threads" \
        --cache "$cache/$name" -o "$work/part_$k.csv" --answer-key "$work/key_$k.json" --quiet
    done
    { echo "# Synthetic: made by the full simulator (scripts/make_concealed.sh), not measured; its settings are kept apart."
      grep -v '^#' "$work/part_0.csv" | head -1
      for k in "${!rhs[@]}"; do grep -v '^#' "$work/part_$k.csv" | tail -n +2; done; } > "$out_dir/$name.csv"
    python3 - "$phi_keys/${name}_delta_phi.json" "$keys/$name.toml" "$table.$key" "$values" "$work"/key_*.json <<'PY'
import json, sys
out, config, key, values, parts = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5:]
keys = [json.load(open(p)) for p in parts]
merged = {"config": config,
          "made_by": "scripts/make_concealed.sh: one synthesize run per humidity with " + key + " = " + values,
          "rh_percent": [r for k in keys for r in k["rh_percent"]],
          "work_function_difference_eV": [v for k in keys for v in k["work_function_difference_eV"]]}
json.dump(merged, open(out, "w"), indent=2)
PY
    rm -rf "$work"
    echo "$out_dir/$name.csv"
    continue
  fi
  tmp=$(mktemp)
  $tribocal synthesize -c "$keys/$name.toml" --rh "$rh" --mass "$mass" --time "$time" \
    --noise "$noise" --noise-floor "$floor" --seed "$seed" --threads "$threads" --cache "$cache/$name" \
    -o "$tmp" --answer-key "$phi_keys/${name}_delta_phi.json" --quiet
  { echo "# Synthetic: made by the full simulator (scripts/make_concealed.sh), not measured; its settings are kept apart."
    grep -v '^#' "$tmp"; } > "$out_dir/$name.csv"
  rm -f "$tmp"
  echo "$out_dir/$name.csv"
done
