#!/usr/bin/env python3
# Usage: python3 docs/results/speed/table.py docs/results/speed/A/*/
# Per run folder: success at 5k/10k/15k/20k/30k steps, at 30/60/90/120 s of training wall time
# (timing.csv at each evaluation), the first evaluation at 95% with its wall time, the lowest
# evaluation after it, and the final 100 episodes (summary.json).
import json, sys, os, glob
# success at equal env steps and at equal wall time, per run folder
STEPS = [5000, 10000, 15000, 20000, 30000]
WALLS = [30, 60, 90, 120]
def load(d):
    evals = {e["step"]: e for e in map(json.loads, open(os.path.join(d, "eval.jsonl")))}
    timing = {}
    for l in list(open(os.path.join(d, "timing.csv")))[1:]:
        s, w, _ = l.strip().split(",")
        timing[int(s)] = float(w)
    return evals, timing
for d in sys.argv[1:]:
    evals, timing = load(d)
    at_step = [f"{round(100*evals[s]['success_rate'])}" if s in evals else "-" for s in STEPS]
    at_wall = []
    for w in WALLS:
        done = [s for s in evals if s in timing and timing[s] <= w]
        at_wall.append(f"{round(100*evals[max(done)]['success_rate'])}" if done else "-")
    first = next((s for s in sorted(evals) if evals[s]["success_rate"] >= 0.95), None)
    after = [round(100*evals[s]["success_rate"]) for s in sorted(evals) if first and s > first]
    fe = os.path.join(d, "summary.json")
    fin = json.load(open(fe))["final_eval"] if os.path.exists(fe) else None
    print(os.path.basename(d.rstrip("/"))[:60], "| steps", " ".join(at_step), "| wall", " ".join(at_wall),
          "| first95", first, timing.get(first) if first else None, "| min after", min(after) if after else None,
          "| final", fin and f"{round(100*fin['success_rate'])}/{round(100*fin['collision_rate'])}/{round(100*fin['timeout_rate'])}")
