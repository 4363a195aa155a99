#!/usr/bin/env python3
"""Sorts the sanitizer reports in fuzz logs by kind and top frame, and says
whether a tribocal frame is among the two top frames (a defect of ours) or
not (a fault inside libhdf5, contained in the process that read the file).
Usage: fuzz/sort_reports.py LOG..."""
import collections
import re
import sys

for path in sys.argv[1:]:
    text = open(path, errors="replace").read()
    reports = re.split(r"\n(?==+\d+==ERROR: |[^\n]*runtime error:)", text)
    kinds = collections.Counter()
    ours = []
    for r in reports:
        m = re.match(r"=+\d+==ERROR: (\w+Sanitizer|libFuzzer): ([\w-]+)", r)
        u = re.match(r"[^\n]*runtime error: ([^\n]*)", r)
        if not (m or u):
            continue
        kind = f"{m.group(1)} {m.group(2)}" if m else "UBSan " + u.group(1)[:60]
        top = [f for _, f in re.findall(r"\n\s+#(\d+) 0x[0-9a-f]+ in (\S+)", r)[:6]]
        # The first named frame inside a library other than the sanitizer's interceptors.
        where = next((f for f in top if not f.startswith("__interceptor")), "?")
        tribo = any("tribo" in f for f in top[:2])
        kinds[(kind, where, tribo)] += 1
        if tribo:
            ours.append(r[:2000])
    print(f"{path}: {sum(kinds.values())} reports")
    for (kind, where, tribo), n in kinds.most_common():
        print(f"  {n:5d}  {kind} in {where}: {'TRIBOCAL' if tribo else 'inside libhdf5'}")
    for r in ours[:3]:
        print(r)
