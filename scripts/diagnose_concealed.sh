#!/usr/bin/env bash
# Diagnoses every table of data/concealed/ (or those named) with the bundled
# calibration bed (or the table's own bed, answers.json "config"), the fidelity check and its correction included, into
# results/concealed/NAME/, then prints the identification table of the
# README from the results and tests/data/concealed/answers.json.
# Usage: scripts/diagnose_concealed.sh [--no-fidelity | --table-only] [NAME ...]
# (--table-only: the table from the results already there.) With the fidelity
# check the table gives the corrected fit, and for log-scale parameters the
# two-standard-error range of the chi^2 profile in brackets.
set -euo pipefail
cd "$(dirname "$0")/.."
tribocal=${TRIBOCAL:-./build/release/apps/tribocal}  # another build: TRIBOCAL=path
cache=${TRIBOCAL_CACHE:-results/responses}            # the records and DEM runs of another build: TRIBOCAL_CACHE=dir
extra=()
run=1
if [[ "${1:-}" == "--no-fidelity" ]]; then extra+=(--no-fidelity); shift; fi
if [[ "${1:-}" == "--table-only" ]]; then run=0; shift; fi
names=("$@")
if [[ ${#names[@]} -eq 0 ]]; then
  for f in data/concealed/*.csv; do names+=("$(basename "$f" .csv)"); done
fi
for name in "${names[@]}"; do
  [[ $run == 1 ]] || break
  start=$(date +%s)
  # The bed that diagnoses it: the calibration bed, or the table's own (answers.json "config").
  config=$(python3 -c "import json,sys; print(json.load(open('tests/data/concealed/answers.json'))['tables'].get(sys.argv[1], {}).get('config', 'data/configs/calibration_bed.toml'))" "$name")
  realizations=$(python3 -c "import json,sys; print(json.load(open('tests/data/concealed/answers.json'))['tables'].get(sys.argv[1], {}).get('realizations', 1))" "$name")
  $tribocal diagnose "data/concealed/$name.csv" -c "$config" -o "results/concealed/$name" \
    --cache "$cache" --threads 2 --realizations "$realizations" -q "${extra[@]}" > /dev/null
  echo "$name: $(( $(date +%s) - start )) s: $(sed -n 3p "results/concealed/$name/diagnosis.txt")" >&2
done
python3 - "${names[@]}" <<'PY'
import json, math, sys
answers = json.load(open("tests/data/concealed/answers.json"))["tables"]
def truth(law, rh):
    if "value" in law: return law["value"]
    if "values" in law: return law["values"][law["rh_percent"].index(rh)]
    return law["value_at_0"] * math.exp(-rh / law["rh_scale_percent"])
def law_text(v):
    if "value" in v: return f"{v['value']:g}"
    if "values" in v: return " → ".join(f"{x:g}" for x in v["values"]) + " over RH " + ", ".join(f"{r:g}" for r in v["rh_percent"])
    return f"{v['value_at_0']:g} e^(−RH/{v['rh_scale_percent']:g})"
SHORT = {"time_constant_s": "τ", "breakdown_field_V_per_m": "E_bd", "q_per_m_uC_per_kg": "(q/m)₀",
         "hold_force_ratio": "hold ratio", "overlap_exponent": "γ", "coated_fraction": "f_c", "impacts_scale": "n_c",
         "restitution": "e", "factor": "×", "onset_rh_percent": "onset (% RH)"}
print("| table | true mechanism (parameters) | found (fitted ± SE) | χ²/dof before → after | ΔAICc to runner-up | held-out σ RMS before → after |")
print("|---|---|---|---|---|---|")
for name in sys.argv[1:]:
    d = json.load(open(f"results/concealed/{name}/diagnosis.json"))
    a = answers[name]
    true = " + ".join(a["expect"]) or "none"
    if a.get("parameters"):
        true += " (" + "; ".join(f"{SHORT[k.split('.')[1]]} " + law_text(v) for k, v in a["parameters"].items()) + ")"
    if a.get("note"): true += " — " + a["note"].split(":")[0]
    base = d["baseline"]
    if d["chosen"] is None:
        found = d["verdict"]
        after, runner, held = "–", "–", "–"
        best = d["candidates"][0]
        print(f"| {name} | {true} | {found} (best: {best['name']}, ΔAICc {best['delta_aicc_to_baseline']:.1f}) | {base['reduced_chi2']:.2f} → – | – | {base['held_out_rms_sigma']:.2f} → – |")
        continue
    c = d.get("corrected") or next(x for x in d["candidates"] if x["name"] == d["chosen"])
    ranked = d["candidates"]
    k = next(i for i, x in enumerate(ranked) if x["name"] == d["chosen"])
    others = [x for i, x in enumerate(ranked) if i != k]
    runner = f"{others[0]['aicc'] - ranked[k]['aicc']:.1f} ({others[0]['name']})" if others else "–"
    ps = []
    for p in c["parameters"]:
        rh = f" at {p['rh_percent']:g} %" if p["rh_percent"] is not None else ""
        if p["at_bound"] or p["no_effect"] or p["standard_error"] is None:
            ps.append(f"{SHORT[p['name']]}{rh} unresolved")
        else:
            r = p.get("range_2se") or [None, None]
            span = f" [{r[0]:.3g}–{r[1]:.3g}]" if r[0] is not None and r[1] is not None else ""
            ps.append(f"{SHORT[p['name']]}{rh} {p['value']:.3g} ± {p['standard_error']:.2g}{span}")
    found = d["chosen"] + " (" + "; ".join(ps) + ")"
    print(f"| {name} | {true} | {found} | {base['reduced_chi2']:.2f} → {c['reduced_chi2']:.2f} | {runner} | {base['held_out_rms_sigma']:.2f} → {c['held_out_rms_sigma']:.2f} |")
PY
