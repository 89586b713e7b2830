"""Environment steps per second from Python: veer's env (one, and vectorised at 1, 8 and 64
copies) beside the PyBullet scene of the paper's baseline, in one run.

    python crates/python/benches/throughput.py --pybullet ../shared/baselines/paper_env.py

Random actions (drawn before timing), episodes reset as they end (their cost included), guidance
off and on. One line of JSON per measurement, then a Markdown table; quote medians of
``--repeats`` (default 3) and the ratios, which come from the same run.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

import veer


def cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def single(make, seconds: float, seed: int = 0) -> float:
    env = make()
    actions = np.random.default_rng(seed).uniform(-1, 1, (4096, 7)).astype(np.float32)
    env.reset(seed=seed)
    steps, episodes = 0, 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions[:256]:
            _, _, terminated, truncated, _ = env.step(a)
            steps += 1
            if terminated or truncated:
                episodes += 1
                env.reset()
        actions = np.roll(actions, 256, axis=0)
    return steps / (time.perf_counter() - start)


def vector(num_envs: int, guidance: str, threads: int, seconds: float, seed: int = 0) -> float:
    env = veer.KukaDynamicObstaclesVectorEnv(num_envs, guidance=guidance, threads=threads)
    actions = np.random.default_rng(seed).uniform(-1, 1, (64, num_envs, 7)).astype(np.float32)
    env.reset(seed=seed)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions:
            env.step(a)
        steps += len(actions) * num_envs
    return steps / (time.perf_counter() - start)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--pybullet", help="path to paper_env.py (PyBullet baseline); skipped if absent")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="threads of the vectorised form (0: all)")
    args = ap.parse_args()

    paper_env = None
    if args.pybullet and os.path.exists(args.pybullet):
        spec = importlib.util.spec_from_file_location("paper_env", args.pybullet)
        paper_env = importlib.util.module_from_spec(spec)
        sys.modules["paper_env"] = paper_env  # its dataclasses look their module up
        spec.loader.exec_module(paper_env)

    cases = []
    for guidance in ("none", "rrt"):
        cases.append((f"veer, one env, guidance {guidance}",
                      lambda g=guidance: single(lambda: veer.KukaDynamicObstaclesEnv(guidance=g), args.seconds)))
        if paper_env is not None:
            rrt = guidance == "rrt"
            cases.append((f"PyBullet paper_env, one env, rrt={rrt}",
                          lambda r=rrt: single(lambda: paper_env.KukaDynamicObstacleEnv(rrt=r), args.seconds)))
        for n in (1, 8, 64):
            cases.append((f"veer vector, {n} envs, guidance {guidance}",
                          lambda n=n, g=guidance: vector(n, g, args.threads, args.seconds)))

    print(f"# {cpu_name()}, {os.cpu_count()} logical CPUs, load {os.getloadavg()[0]:.2f}, "
          f"{args.seconds:.0f} s x {args.repeats} per row (rounds interleaved)")
    results = {name: [] for name, _ in cases}
    for _ in range(args.repeats):
        for name, run in cases:
            results[name].append(run())
    medians = {}
    for name, _ in cases:
        medians[name] = statistics.median(results[name])
        print(json.dumps({"case": name, "steps_per_s": results[name], "median": medians[name]}))
    print("\n| case | steps/s (median) | vs PyBullet |\n|---|---:|---:|")
    for name, _ in cases:
        g = "rrt=True" if "guidance rrt" in name or "rrt=True" in name else "rrt=False"
        base = medians.get(f"PyBullet paper_env, one env, {g}")
        ratio = f"{medians[name] / base:,.0f}x" if base else "—"
        print(f"| {name} | {medians[name]:,.0f} | {ratio} |")


if __name__ == "__main__":
    main()
