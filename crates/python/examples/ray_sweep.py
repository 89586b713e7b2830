"""A grid of `veer train` runs (scenarios x seeds) as Ray tasks, one CPU each, then `veer report`.

    cargo build --release -p veer-experiments --bin veer
    pip install "ray[default]"
    python crates/python/examples/ray_sweep.py --steps 100000 --seeds 0 1 2 \\
        --scenarios sac_rrt sac ddpg_rrt ddpg sac_residual --out runs/ray

Every task runs `veer train ... --resume --threads 1`, so a sweep that is interrupted (or a
node that is lost) continues where its checkpoints left off when the same command is run again;
finished runs are not trained twice. The same script runs on a laptop (`ray.init()`, the
default) and on a cluster (`--address auto`, with `--out` on a file system every node sees and
`--veer` a path that exists on every node). It ends with one JSON line per run (scenario, seed,
success rate) and the report of the whole folder (`veer report OUT`: plots, report.md,
results.json).

Scenarios are `<algo>_<guidance>[_<variant>]` as `veer train` names them: `sac` and `ddpg`
without guidance, `sac_rrt`, `ddpg_rrt`, `sac_residual`, `sac_rrt_demo_bc_fixedref`, ...
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import ray

def parse_scenario(name: str, variants: list) -> tuple:
    """`sac_rrt_demo_bc_fixedref` -> ("sac", "rrt", "demo_bc_fixedref")."""
    algo, _, rest = name.partition("_")
    if algo not in ("sac", "ddpg"):
        raise ValueError(f"scenario {name!r} does not start with sac_ or ddpg_")
    if not rest:
        return algo, "none", None
    guidance, _, variant = rest.partition("_")
    if guidance not in ("rrt", "spacetime", "replan", "residual"):
        raise ValueError(f"scenario {name!r}: unknown guidance {guidance!r}")
    if variant and variant not in variants:
        raise ValueError(f"scenario {name!r}: unknown variant {variant!r} (known: {variants})")
    return algo, guidance, variant or None


def known_variants(veer: str) -> list:
    """The `--variant` names this `veer` binary knows (from its help text)."""
    text = subprocess.run([veer, "train", "--help"], capture_output=True, text=True).stdout
    line = next((l for l in text.splitlines() if "applied over --config:" in l), "")
    return [v.strip() for v in line.split("applied over --config:")[-1].split(",") if v.strip()]


@ray.remote(num_cpus=1)
def train(veer: str, scenario: str, seed: int, steps: int, out: str, variants: list,
          config: str | None = None) -> dict:
    """Trains (or resumes, or finds finished) one run; returns its summary.json."""
    algo, guidance, variant = parse_scenario(scenario, variants)
    cmd = [veer, "train", "--algo", algo, "--guidance", guidance, "--seed", str(seed),
           "--steps", str(steps), "--out", out, "--resume", "--threads", "1"]
    if config:
        cmd += ["--config", config]
    if variant:
        cmd += ["--variant", variant]
    log = Path(out) / f"{scenario}-seed{seed}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a") as f:
        proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT)
        try:
            code = proc.wait()
        finally:
            # cancelled (ray.cancel raises KeyboardInterrupt here): stop the run too; its
            # checkpoints are written atomically, so the next sweep resumes from the last one
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
    if code != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({code}); see {log}")
    prefix = f"{scenario}__{algo}__{guidance}__{seed}__"
    runs = sorted(p for p in Path(out).glob(prefix + "*") if (p / "summary.json").exists())
    if not runs:
        raise RuntimeError(f"{scenario} seed {seed}: no summary.json under {out}")
    summary = json.loads((runs[-1] / "summary.json").read_text())
    summary["run_dir"] = str(runs[-1])
    return summary


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--veer", default=os.environ.get("VEER_BIN", "target/release/veer"),
                    help="the veer binary (default $VEER_BIN, else target/release/veer)")
    ap.add_argument("--scenarios", nargs="+", default=["sac_rrt", "sac", "ddpg_rrt", "ddpg"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--out", default="runs/ray")
    ap.add_argument("--address", default=None, help="Ray cluster address ('auto' on a cluster)")
    ap.add_argument("--config", default=None,
                    help="a TOML run configuration passed to every run (veer train --config)")
    args = ap.parse_args()

    veer = str(Path(args.veer).resolve())
    if not os.access(veer, os.X_OK):
        print(f"no veer binary at {veer}: cargo build --release -p veer-experiments --bin veer",
              file=sys.stderr)
        return 2
    variants = known_variants(veer)
    for s in args.scenarios:
        parse_scenario(s, variants)  # fail before anything starts
    out = str(Path(args.out).resolve())
    config = str(Path(args.config).resolve()) if args.config else None

    ray.init(address=args.address)
    tasks = {
        train.remote(veer, s, seed, args.steps, out, variants, config): (s, seed)
        for s in args.scenarios
        for seed in args.seeds
    }
    pending = list(tasks)
    try:
        failed = collect(tasks, pending)
    except KeyboardInterrupt:
        # Ctrl-C: cancel the tasks, which stop their runs (else they would train on, orphaned)
        for ref in pending:
            ray.cancel(ref)
        ray.wait(pending, num_returns=len(pending), timeout=60)
        print("interrupted: the same command resumes every unfinished run", file=sys.stderr)
        return 130
    report = subprocess.run([veer, "report", out])
    return 1 if failed or report.returncode else 0


def collect(tasks: dict, pending: list) -> int:
    """Prints one JSON line per run as it finishes (removing it from `pending`); returns how
    many failed."""
    failed = 0
    while pending:
        # a timeout, so that Ctrl-C reaches this thread while it waits
        ready, rest = ray.wait(pending, num_returns=1, timeout=1.0)
        pending[:] = rest
        if not ready:
            continue
        scenario, seed = tasks[ready[0]]
        try:
            s = ray.get(ready[0])
            final = s.get("final_eval", {})
            print(json.dumps({"scenario": scenario, "seed": seed,
                              "success_rate": final.get("success_rate"),
                              "collision_rate": final.get("collision_rate"),
                              "steps_per_s": s.get("steps_per_s"), "run_dir": s["run_dir"]}),
                  flush=True)
        except Exception as e:  # one failed run does not stop the others
            failed += 1
            print(json.dumps({"scenario": scenario, "seed": seed, "error": str(e)}), flush=True)
    return failed


if __name__ == "__main__":
    sys.exit(main())
