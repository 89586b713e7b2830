"""Runs a trained veer policy on its own scene with Gymnasium, as a controller would call it.

    python crates/python/examples/policy_rollout.py [RUN_DIR_OR_ONNX] [EPISODES]

Default: the main command's committed result run (docs/results/main-policy).
"""

import sys
from pathlib import Path

import veer

root = Path(__file__).resolve().parents[3]
path = sys.argv[1] if len(sys.argv) > 1 else next((root / "docs/results/main-policy").glob("*__*"))
episodes = int(sys.argv[2]) if len(sys.argv) > 2 else 5

policy = veer.load_policy(path)
env = policy.make_env()
print(f"{policy}: {env.observation_space.shape[0]}-D observation, {env.metadata['render_fps']} Hz")
for seed in range(episodes):
    obs, _ = env.reset(seed=seed)
    steps, done = 0, False
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        done = terminated or truncated
    outcome = "success" if info["success"] else "collision" if info["collision"] else "time-out"
    print(f"seed {seed}: {outcome} after {steps} steps ({steps * env.unwrapped.config['dt_s']:.1f} s)")
