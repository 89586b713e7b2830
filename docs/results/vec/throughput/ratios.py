#!/usr/bin/env python3
# Usage: python3 docs/results/vec/throughput/ratios.py
# Steps/s over steps 1,000-4,000 of each round (veer: timing.csv; SB3: summary.json), the
# medians, and each SB3 round against the veer rounds run just before and after it.
import csv, json, os, statistics

here = os.path.dirname(os.path.abspath(__file__))
# The order the rounds ran in: three sets, veer and SB3 alternating.
ORDER = ["v1", "s1", "v2", "s2", "v3", "s3", "v4",
         "s4", "v5", "s5", "v6", "s6", "v7",
         "v8", "s7", "v9", "s8", "v10", "s9", "v11"]


def rate(name):
    n = name[1:]
    if name[0] == "v":
        rows = {int(r["step"]): float(r["wall_s"])
                for r in csv.DictReader(open(os.path.join(here, f"veer_round{n}_timing.csv")))}
        return 3000 / (rows[4000] - rows[1000]), "veer"
    s = json.load(open(os.path.join(here, f"sb3_round{n}_summary.json")))
    return s["window_steps_per_s"], s["vec_env"]


rates = {k: rate(k) for k in ORDER}
veer = [r for r, kind in rates.values() if kind == "veer"]
sb3 = [r for r, kind in rates.values() if kind == "DummyVecEnv"]
print("veer", [round(r, 1) for r in veer], "median", round(statistics.median(veer), 1))
print("SB3 DummyVecEnv", sb3, "median", round(statistics.median(sb3), 1))
print("SubprocVecEnv", [r for r, kind in rates.values() if kind == "SubprocVecEnv"])
print("ratio of the medians", round(statistics.median(veer) / statistics.median(sb3), 2))
pairs = []
for i, k in enumerate(ORDER):
    if rates[k][1] != "DummyVecEnv":
        continue
    for j in (i - 1, i + 1):
        if 0 <= j < len(ORDER) and rates[ORDER[j]][1] == "veer":
            pairs.append(rates[ORDER[j]][0] / rates[k][0])
print("pairwise", sorted(round(p, 2) for p in pairs), "median", round(statistics.median(pairs), 2))
