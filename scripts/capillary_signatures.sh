#!/usr/bin/env bash
# The bed-level signatures of liquid bridges at the glass (docs/physics.md,
# "Capillary bridges"): the calibration bed at two mass loadings, vibrated
# for VIB seconds (alpha = 100) at Delta phi = 1 eV, with [contact.capillary]
# off and on at several humidities. Writes one line per run to OUT (CSV):
# wall impacts per sphere and second of vibration (base, side), the mean
# normal impact speed at the walls in the vibration phase, the spheres
# bridged to a wall (mean over the second half) and q/m at the end (per eV).
# Usage: scripts/capillary_signatures.sh [OUT] (default results/capillary_signatures.csv)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-results/capillary_signatures.csv}
vib=${VIB:-2.0}
bin=build/release/apps/tribocal
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$(dirname "$out")"
echo "mass_g,capillary,rh_percent,base_impacts_per_sphere_s,side_impacts_per_sphere_s,mean_wall_impact_speed_m_per_s,mean_wall_bridges,q_per_m_uC_per_kg" > "$out.part"
for mass in 0.5 1.0; do
  for run in off:0 on:50 on:70 on:80 on:90; do
    cap=${run%%:*} rh=${run##*:}
    cfg=$work/bed_${mass}_${cap}_${rh}.toml
    sed -e "s/^mass_loading_g = .*/mass_loading_g = $mass/" -e "s/^vibration_time_s = .*/vibration_time_s = $vib/" \
        -e "s/^relative_humidity_percent = 50.0/work_function_difference_eV = 1.0/" \
        -e '/^\[charging.humidity_curve\]/,/^work_function_difference_eV = \[/d' \
        -e "s#^directory = .*#directory = \"out_${mass}_${cap}_${rh}\"#" data/configs/calibration_bed.toml > "$cfg"
    if [ "$cap" = on ]; then printf '\n[contact.capillary]\nenabled = true\nrelative_humidity_percent = %s\n' "$rh" >> "$cfg"; fi
    "$bin" simulate -q --no-plot "$cfg" > /dev/null
    # The sphere count the run inserted (its summary.json).
    spheres=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['num_particles'])" \
              "$work/out_${mass}_${cap}_${rh}/summary.json")
    awk -F, -v mass="$mass" -v cap="$cap" -v rh="$rh" -v spheres="$spheres" '
      NR == 1 { for (i = 1; i <= NF; ++i) col[$i] = i; next }
      { t[NR] = $col["vibration_time_s"]; base[NR] = $col["base_impacts_total"]; side[NR] = $col["side_impacts_total"];
        lid[NR] = $col["lid_impacts_total"];
        speed[NR] = $col["mean_wall_impact_speed_m_per_s"]; bridges[NR] = $col["wall_bridges"]; q[NR] = $col["q_per_m_uC_per_kg"];
        n = NR; if (t[NR] == 0) start = NR }
      END {
        span = t[n] - t[start]
        # The mean impact speed of the vibration phase alone (the column is cumulative from the start).
        all_n = base[n] + lid[n] + side[n]; all_s = base[start] + lid[start] + side[start]
        vib_speed = (speed[n] * all_n - speed[start] * all_s) / (all_n - all_s)
        half = 0; sum = 0
        for (k = start; k <= n; ++k) if (t[k] >= 0.5 * t[n]) { sum += bridges[k]; ++half }
        printf "%s,%s,%s,%.4g,%.4g,%.4g,%.4g,%.4g\n", mass, cap, rh, (base[n] - base[start]) / spheres / span,
               (side[n] - side[start]) / spheres / span, vib_speed, sum / half, q[n]
      }' "$work/out_${mass}_${cap}_${rh}/timeseries.csv" >> "$out.part"
    tail -1 "$out.part"
  done
done
mv "$out.part" "$out"
echo "capillary_signatures: $out"
