#!/usr/bin/env python3
"""Summarizes scripts/concealed_draws.sh output: per table, how often the
truth was named (with 95 % Clopper-Pearson intervals), and per parameter how
often its 2-SE range held the truth.
Usage: python3 scripts/summarize_draws.py results/concealed_draws.csv"""
import csv, math, sys
from collections import defaultdict

def binom_cdf(k, n, p):
    return sum(math.comb(n, i) * p**i * (1 - p)**(n - i) for i in range(k + 1))

def clopper_pearson(k, n, level=0.95):
    a = (1 - level) / 2
    def solve(f):
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if f(mid): hi = mid
            else: lo = mid
        return 0.5 * (lo + hi)
    lower = 0.0 if k == 0 else solve(lambda p: 1 - binom_cdf(k - 1, n, p) >= a)
    upper = 1.0 if k == n else solve(lambda p: binom_cdf(k, n, p) <= a)
    return lower, upper

def rate(k, n):
    lo, hi = clopper_pearson(k, n)
    return f"{k}/{n} [{100 * lo:.0f}–{100 * hi:.0f} %]"

rows = list(csv.DictReader(open(sys.argv[1])))
tables = defaultdict(dict)
cover = defaultdict(lambda: [0, 0])
for r in rows:
    tables[r["table"]][r["draw"]] = r
    key = (r["table"], r["parameter"], r["rh_percent"])
    if r["in_range"] != "":
        cover[key][0] += int(r["in_range"])
        cover[key][1] += 1
print("| table | draws | named right | no missing physics | other verdict | median s per draw |")
print("|---|---|---|---|---|---|")
expect = {"c13": "wall_restitution", "c14": "friction", "c15": "capillary_bridges"}
for t, draws in sorted(tables.items()):
    n = len(draws)
    right = sum(1 for r in draws.values() if r["chosen"] == expect.get(t))
    none = sum(1 for r in draws.values() if r["verdict"] == "no missing physics detected")
    secs = sorted(int(r["seconds"]) for r in draws.values())
    print(f"| {t} | {n} | {rate(right, n)} | {rate(none, n)} | {n - right - none} | {secs[len(secs) // 2]} |")
print()
print("| table | parameter | RH % | 2-SE range holds the truth | mean fitted (truth) |")
print("|---|---|---|---|---|")
for (t, p, rh), (k, n) in sorted(cover.items()):
    vals = [float(r["value"]) for r in rows if r["table"] == t and r["parameter"] == p and r["rh_percent"] == rh]
    truth = next(float(r["truth"]) for r in rows if r["table"] == t and r["parameter"] == p and r["rh_percent"] == rh)
    print(f"| {t} | {p} | {rh or 'shared'} | {rate(k, n)} | {sum(vals) / len(vals):.4g} ({truth:g}) |")
