"""Python against `cargo run --example rollout`: the same observations and rewards, bit for bit."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import veer

ROOT = Path(__file__).resolve().parents[3]


def rollout_binary():
    env = os.environ.get("VEER_ROLLOUT")
    if env:
        return Path(env)
    for profile in ("release", "debug"):
        p = ROOT / "target" / profile / "examples" / "rollout"
        if p.exists():
            return p
    return None


@pytest.mark.parametrize("guidance", ["rrt", "residual"])
def test_observations_and_rewards_match_the_rust_rollout_bit_for_bit(tmp_path, guidance):
    binary = rollout_binary()
    if binary is None:
        pytest.skip("no rollout binary: build it with `cargo build --example rollout` or set VEER_ROLLOUT")
    scenario = tmp_path / "scene.toml"
    scenario.write_text(f'max_steps = 60\n[guidance]\nmode = "{guidance}"\n')
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1.2, 1.2, (200, 7)).astype(np.float32)
    stdin = "".join(json.dumps([float(x) for x in a]) + "\n" for a in actions)
    seed, episodes = 40, 2
    out = subprocess.run(
        [str(binary), "--scenario", str(scenario), "--policy", "stdin",
         "--seed", str(seed), "--episodes", str(episodes)],
        input=stdin, capture_output=True, text=True, check=True,
    ).stdout.splitlines()
    rust = [json.loads(line) for line in out[:-1]]
    env = veer.KukaDynamicObstaclesEnv(config_file=scenario)
    k = 0
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        while True:
            obs, reward, terminated, truncated, info = env.step(actions[k])
            r = rust[k]
            assert (r["episode"], r["step"]) == (episode, info["step"])
            np.testing.assert_array_equal(obs, np.array(r["observation"], dtype=np.float32))
            assert reward == r["reward"]
            assert info["min_distance_m"] == r["min_distance_m"]
            assert (terminated, truncated) == (r["terminated"], r["truncated"])
            k += 1
            if terminated or truncated:
                break
    assert k == len(rust)
