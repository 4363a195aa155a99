#!/usr/bin/env bash
# Coverage over noise draws of a concealed table: the same clean coupled-DEM
# series as data/concealed/NAME.csv (scripts/make_concealed.sh, its runs
# cached), each draw with new noise (seed + 1000 d), diagnosed with the
# calibration bed (--no-fidelity, every candidate). One line per draw and
# parameter to OUT: the verdict, the chosen candidate, the fitted value, its
# SE and 2-SE profile range, the truth (tests/data/concealed/answers.json)
# and whether the range holds it. Resumes: draws already in OUT are skipped.
# Usage: scripts/concealed_draws.sh NAME DRAWS [OUT]   (default results/concealed_draws_NAME.csv)
set -euo pipefail
cd "$(dirname "$0")/.."
name=$1 draws=$2
out=${3:-results/concealed_draws_$name.csv}
tribocal=${TRIBOCAL:-./build/release/apps/tribocal}
cache=${TRIBOCAL_CACHE:-results/responses}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
[[ -f "$out" ]] || echo "table,draw,verdict,chosen,parameter,rh_percent,value,standard_error,range_lower,range_upper,truth,in_range,seconds" > "$out"
for d in $(seq 1 "$draws"); do
  if grep -q "^$name,$d," "$out"; then continue; fi
  start=$(date +%s)
  NOISE_DRAW=$d CONCEALED_OUT=$work/tables TRIBOCAL=$tribocal scripts/make_concealed.sh "$name" > /dev/null
  "$tribocal" diagnose "$work/tables/$name.csv" -c data/configs/calibration_bed.toml -o "$work/d$d" \
    --cache "$cache" --threads 2 -q --no-fidelity --no-plot > /dev/null
  python3 - "$name" "$d" "$work/d$d/diagnosis.json" "$(( $(date +%s) - start ))" >> "$out" <<'PY'
import json, math, sys
name, draw, path, seconds = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
a = json.load(open("tests/data/concealed/answers.json"))["tables"][name]
d = json.load(open(path))
chosen = next((c for c in d["candidates"] if c["name"] == d.get("chosen")), None) if d.get("chosen") else None
def truth(law, rh):
    if "value" in law: return law["value"]
    if "values" in law: return law["values"][law["rh_percent"].index(rh)]
    return law["value_at_0"] * math.exp(-rh / law["rh_scale_percent"])
chosen_name = d["chosen"] or "none"
expect = a["expect"][0] if a["expect"] else None
# The truth's candidate, chosen or not: its parameters and ranges.
fit = next((c for c in d["candidates"] if c["name"] == expect), None)
rows = []
for key, law in (a.get("parameters") or {}).items():
    mech, par = key.split(".")
    for p in (fit["parameters"] if fit else []):
        if p["mechanism"] != mech or p["name"] != par: continue
        rh = p["rh_percent"]
        t = truth(law, rh if rh is not None else 0.0)
        lo, hi = p["range_2se"]
        inside = lo is not None and hi is not None and lo <= t <= hi
        se = p["standard_error"]
        rows.append(f"{name},{draw},{d['verdict']},{chosen_name},{key},{'' if rh is None else rh},{p['value']:.6g},"
                    f"{'' if se is None else format(se, '.4g')},{'' if lo is None else format(lo, '.6g')},"
                    f"{'' if hi is None else format(hi, '.6g')},{t:.6g},{int(inside)},{seconds}")
if not rows:
    rows.append(f"{name},{draw},{d['verdict']},{chosen_name},,,,,,,,,{seconds}")
print("\n".join(rows))
PY
  tail -n +2 "$out" | grep "^$name,$d," | cut -d, -f3,4,6,7,9-12 | tr '\n' ' '; echo
done
