"""Stable-Baselines3: the VecEnv against DummyVecEnv, and SAC learning on it (needs torch)."""

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import veer  # noqa: E402
from veer.sb3 import VeerVecEnv  # noqa: E402

CONFIG = {"max_steps": 30, "guidance": {"mode": "rrt"}}


def test_matches_dummy_vec_env_bit_for_bit():
    n = 4
    ours = VeerVecEnv(n, CONFIG, threads=2)
    ref = DummyVecEnv([lambda: veer.KukaDynamicObstaclesEnv(CONFIG) for _ in range(n)])
    ours.seed(3)
    ref.seed(3)
    np.testing.assert_array_equal(ours.reset(), ref.reset())
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(100):
        a = rng.uniform(-1, 1, (n, 7)).astype(np.float32)
        oa, ra, da, ia = ours.step(a)
        ob, rb, db, ib = ref.step(a)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(da, db)
        for x, y in zip(ia, ib):
            if "terminal_observation" in y:
                ended += 1
                np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"])
                assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
                assert x["is_success"] == y["is_success"]
    assert ended >= n


@pytest.mark.slow
def test_sac_learns_for_a_few_thousand_steps_without_error():
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(1)
    env = VeerVecEnv(1, guidance="rrt", threads=1)
    model = SAC("MlpPolicy", env, learning_starts=1000, seed=0, verbose=0, device="cpu")
    model.learn(3000)
    assert model.num_timesteps == 3000
    assert len(model.ep_info_buffer) >= 10  # episodes reported through info["episode"]
    obs = env.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (1, 7) and np.all(np.abs(action) <= 1)
