"""The vectorised environment against Gymnasium's own SyncVectorEnv of single environments."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import veer

# Short episodes, so that auto-resets happen often; obstacles on, so some episodes collide.
CONFIG = {"max_steps": 30, "guidance": {"mode": "rrt"}}


def run(env, steps, seed):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = [(obs.copy(), None, None, None, None)]
    for _ in range(steps):
        a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, rew, term, trunc, info = env.step(a)
        final = info.get("final_obs")
        final = None if final is None else [None if f is None else np.asarray(f) for f in final]
        out.append((obs.copy(), rew.copy(), term.copy(), trunc.copy(), final))
    return out


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("threads", [1, 2])
def test_matches_sync_vector_env_bit_for_bit(mode, threads):
    n = 5
    ours = veer.KukaDynamicObstaclesVectorEnv(n, CONFIG, threads=threads, autoreset_mode=mode)
    ref = SyncVectorEnv(
        [lambda: veer.KukaDynamicObstaclesEnv(CONFIG) for _ in range(n)], autoreset_mode=mode
    )
    assert ours.observation_space == ref.observation_space
    assert ours.action_space == ref.action_space
    a, b = run(ours, 100, seed=11), run(ref, 100, seed=11)
    ended = 0
    for (oa, ra, ta, ua, fa), (ob, rb, tb, ub, fb) in zip(a, b):
        np.testing.assert_array_equal(oa, ob)
        if ra is None:
            continue
        np.testing.assert_array_equal(ra, rb.astype(np.float64))
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(ua, ub)
        ended += int(ta.sum() + ua.sum())
        assert (fa is None) == (fb is None)
        if fa is not None:
            for x, y in zip(fa, fb):
                assert (x is None) == (y is None)
                if x is not None:
                    np.testing.assert_array_equal(x, y)
    assert ended >= n  # every copy ended at least one episode


def test_make_vec_uses_the_rust_batch():
    env = gym.make_vec(veer.ENV_ID, num_envs=8, vectorization_mode="vector_entry_point")
    assert isinstance(env.unwrapped, veer.KukaDynamicObstaclesVectorEnv)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8, 14) and obs.dtype == np.float32
    obs, rew, term, trunc, info = env.step(env.action_space.sample())
    assert rew.shape == (8,) and term.dtype == np.bool_ and info["success"].shape == (8,)


def test_bad_actions_and_sizes_are_value_errors():
    env = veer.KukaDynamicObstaclesVectorEnv(3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((2, 7)))
    bad = np.zeros((3, 7))
    bad[2, 4] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        env.step(bad)
    with pytest.raises(ValueError, match="num_envs"):
        veer.KukaDynamicObstaclesVectorEnv(0)
    with pytest.raises(ValueError, match="seeds"):
        env.reset(seed=[1, 2])


def test_step_before_reset_is_a_runtime_error():
    with pytest.raises(RuntimeError, match="reset"):
        veer.KukaDynamicObstaclesVectorEnv(2).step(np.zeros((2, 7)))


def test_render_returns_each_copys_picture():
    env = veer.KukaDynamicObstaclesVectorEnv(
        2, guidance="rrt", render_mode="rgb_array", render_width=64, render_height=48
    )
    env.reset(seed=0)
    frames = env.render()
    assert len(frames) == 2 and all(f.shape == (48, 64, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # two seeds, two obstacle phases
