"""Where a controller loses its episodes: reads the per-step JSON lines of the rollout example
and prints, per outcome, the episodes, the mean share of failed re-plans, and the episodes by
number of spheres. Standard library only.

    cargo run --release --example rollout -- --scenario docs/results/dynamic/dynamic_fullspeed.toml \
        --guidance space-time --policy reference --safety cbf --seed 2000000 --episodes 100 \
        | python3 docs/results/dynamic/spacetime_screens/failures.py
"""

import json
import sys
from collections import Counter

last, spheres = {}, {}
for line in sys.stdin:
    d = json.loads(line)
    if "episode" not in d:
        continue  # the summary line
    last[d["episode"]] = d
    spheres.setdefault(d["episode"], len(d["obstacle_distances_m"]))

by_spheres = Counter()
for outcome in ("success", "collision", "timeout"):
    eps = [
        e
        for e, d in last.items()
        if (d["success"] and outcome == "success")
        or (d["collision"] and outcome == "collision")
        or (not d["success"] and not d["collision"] and outcome == "timeout")
    ]
    failed = [last[e]["replan_failures"] / max(last[e]["replans"], 1) for e in eps]
    share = sum(failed) / len(failed) if failed else 0.0
    counts = Counter(spheres[e] for e in eps)
    print(
        f"{outcome}: {len(eps)} episodes, {100 * share:.0f}% of re-plans failed on average, "
        f"by spheres {dict(sorted(counts.items()))}"
    )
    by_spheres.update(counts)
print(f"all: by spheres {dict(sorted(by_spheres.items()))}")
