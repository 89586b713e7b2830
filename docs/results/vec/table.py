#!/usr/bin/env python3
# Usage: python3 docs/results/vec/table.py docs/results/vec/hold_n2/*/
# Per run folder: the 20-episode success at 1k, 2k, 3k, 4k, 6k, 10k steps, at 5, 10, 15, 20, 30 s
# of training wall time (timing.csv has a line before every evaluation), the first evaluation
# at 95% with its wall time, the lowest evaluation after it, and the final 100 episodes.
import json, os, sys

STEPS = [1000, 2000, 3000, 4000, 6000, 10000]
WALLS = [5, 10, 15, 20, 30]
for d in sys.argv[1:]:
    evals = {e["step"]: e for e in map(json.loads, open(os.path.join(d, "eval.jsonl")))}
    timing = {}
    for line in list(open(os.path.join(d, "timing.csv")))[1:]:
        s, w, _ = line.strip().split(",")
        timing[int(s)] = float(w)
    pct = lambda s: str(round(100 * evals[s]["success_rate"]))
    at_step = [pct(s) if s in evals else "-" for s in STEPS]
    at_wall = []
    for w in WALLS:
        done = [s for s in evals if s in timing and timing[s] <= w]
        at_wall.append(pct(max(done)) if done else "-")
    first = next((s for s in sorted(evals) if evals[s]["success_rate"] >= 0.95), None)
    after = [round(100 * evals[s]["success_rate"]) for s in sorted(evals) if first and s > first]
    summary = json.load(open(os.path.join(d, "summary.json")))
    f = summary["final_eval"]
    seed = summary["seed"]
    print(f"| {seed} | {first} steps, {timing.get(first, float('nan')):.1f} s | {' / '.join(at_step)} "
          f"| {' / '.join(at_wall)} | {min(after) if after else '-'} "
          f"| {round(100 * f['success_rate'])} / {round(100 * f['collision_rate'])} / "
          f"{round(100 * f['timeout_rate'])} | {summary['steps_per_s']:.0f} |")
