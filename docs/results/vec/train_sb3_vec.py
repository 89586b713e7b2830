"""Stable-Baselines3 SAC on the PyBullet reference env with N copies per iteration.

The peer of `veer train --n-envs N --gradient-steps G`: the paper's SAC settings of
`shared/baselines/train_sb3.py` (learning_rate 5e-5, batch 512, buffer 1e7, ent_coef 0.1,
gamma 0.99, net_arch [256, 256], learning_starts 1000, RRT guidance) with `n_envs` copies in
a vectorised env (`DummyVecEnv`, SB3's default, or `SubprocVecEnv` with `--subproc`),
`train_freq = 1` (one iteration: one step of every copy) and `gradient_steps = G` after each.

Throughput is environment steps per second (every copy's, updates included) over the
`--window` steps after learning_starts, as in train_sb3.py.

    python docs/results/vec/train_sb3_vec.py --baselines ../shared/baselines \
        --n-envs 2 --gradient-steps 1 --threads 2 --steps 4000 --window 3000 --out OUT
"""

import argparse
import json
import os
import sys
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--baselines", required=True, help="folder holding paper_env.py")
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--gradient-steps", type=int, default=1)
    ap.add_argument("--subproc", action="store_true", help="SubprocVecEnv instead of DummyVecEnv")
    ap.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--window", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    sys.path.insert(0, os.path.abspath(args.baselines))

    import torch
    torch.set_num_threads(args.threads)
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from paper_env import KukaDynamicObstacleEnv

    os.makedirs(args.out, exist_ok=True)
    env = make_vec_env(lambda: KukaDynamicObstacleEnv(rrt=True), n_envs=args.n_envs,
                       seed=args.seed, vec_env_cls=SubprocVecEnv if args.subproc else DummyVecEnv)
    learning_starts = 1000
    model = SAC("MlpPolicy", env, learning_rate=5e-5, batch_size=512, buffer_size=10_000_000,
                ent_coef=0.1, gamma=0.99, train_freq=1, gradient_steps=args.gradient_steps,
                learning_starts=learning_starts, policy_kwargs=dict(net_arch=[256, 256]),
                seed=args.seed, device="cpu")

    class Window(BaseCallback):
        """Wall and process CPU time when num_timesteps first reaches each mark."""

        def __init__(self):
            super().__init__()
            self.marks = {}

        def _on_step(self):
            n = self.num_timesteps
            for key, at in (("start", learning_starts), ("end", learning_starts + args.window)):
                if n >= at and key not in self.marks:
                    self.marks[key] = (n, time.perf_counter(), time.process_time())
            return True

    cb = Window()
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.steps, callback=cb)
    wall = time.perf_counter() - t0
    (n0, w0, c0), (n1, w1, c1) = cb.marks["start"], cb.marks["end"]
    summary = dict(n_envs=args.n_envs, gradient_steps=args.gradient_steps,
                   vec_env="SubprocVecEnv" if args.subproc else "DummyVecEnv",
                   torch_threads=torch.get_num_threads(), timesteps=model.num_timesteps,
                   train_wall_s=round(wall, 1), window_steps=[n0, n1],
                   window_steps_per_s=round((n1 - n0) / (w1 - w0), 1),
                   window_cpu_over_wall=round((c1 - c0) / (w1 - w0), 2),
                   load_avg_end=os.getloadavg())
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
