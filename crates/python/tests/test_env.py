"""The single environment: Gymnasium's checker, spaces, info, configuration, errors."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import veer


@pytest.mark.parametrize("guidance", ["none", "rrt", "residual"])
def test_gymnasium_check_env_passes_without_warnings(guidance):
    # Through `make`, so the checker also tests the render modes through the env's spec.
    env = gym.make(veer.ENV_ID, guidance=guidance, render_mode="rgb_array").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


def test_make_registers_the_id_and_passes_keyword_arguments():
    env = gym.make(veer.ENV_ID, guidance="rrt", observation="extended")
    assert env.unwrapped.config["guidance"]["mode"] == "rrt"
    assert env.observation_space.shape == (14 + 2 * 3 + 9,)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)


def test_spaces_are_float32_boxes_of_the_paper_state():
    env = veer.KukaDynamicObstaclesEnv()
    assert env.observation_space.shape == (14,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (7,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)


def test_info_has_every_reward_term_and_they_sum_to_the_reward():
    env = veer.KukaDynamicObstaclesEnv(guidance="rrt")
    _, info = env.reset(seed=0)
    rng = np.random.default_rng(0)
    terms = [k for k in info if k.startswith("reward_")]
    assert len(terms) == 8
    for _ in range(50):
        _, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 7))
        assert reward == pytest.approx(sum(info[k] for k in terms), rel=1e-12, abs=1e-9)
        for key in ("min_distance_m", "target_distance_m", "obstacle_distances_m", "ee_m"):
            assert key in info
        assert info["success"] == info["is_success"]
        if terminated or truncated:
            break


def test_episode_ends_with_truncation_at_max_steps_and_then_needs_reset():
    env = veer.KukaDynamicObstaclesEnv({"max_steps": 5, "obstacles": []})
    env.reset(seed=0)
    flags = [env.step(np.zeros(7))[2:4] for _ in range(5)]
    assert flags[:4] == [(False, False)] * 4 and flags[4] == (False, True)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(7))


def test_same_seed_same_episode_and_unseeded_resets_continue_the_stream():
    a, b = veer.KukaDynamicObstaclesEnv(guidance="rrt"), veer.KukaDynamicObstaclesEnv(guidance="rrt")
    np.testing.assert_array_equal(a.reset(seed=7)[0], b.reset(seed=7)[0])
    np.testing.assert_array_equal(a.reset()[0], b.reset()[0])
    assert not np.array_equal(a.reset(seed=7)[0], a.reset(seed=8)[0])


def test_config_from_a_toml_file_then_a_dict_merged_field_by_field(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text('max_steps = 50\n[guidance]\nmode = "rrt"\nclearance_m = 0.03\n')
    env = veer.KukaDynamicObstaclesEnv({"guidance": {"clearance_m": 0.05}}, config_file=path)
    assert env.config["max_steps"] == 50
    assert env.config["guidance"]["mode"] == "rrt"
    assert env.config["guidance"]["clearance_m"] == 0.05
    assert env.config["dt_s"] == pytest.approx(1 / 24)


@pytest.mark.parametrize(
    "config, field",
    [
        ({"dt_s": -1.0}, "dt_s"),
        ({"bogus": 1}, "bogus"),
        ({"guidance": {"mode": "teleport"}}, "teleport"),
        ({"target_m": [5.0, 0.0, 0.0]}, "target"),
        ({"start_q_rad": [0.0] * 3}, "start_q_rad"),
        ({"reward": {"success_bonus": float("nan")}}, "success_bonus"),
    ],
)
def test_bad_config_is_a_value_error_naming_the_field(config, field):
    with pytest.raises(ValueError, match=field):
        veer.KukaDynamicObstaclesEnv(config)


def test_missing_or_malformed_files_are_value_errors(tmp_path):
    with pytest.raises(ValueError, match="no-such"):
        veer.KukaDynamicObstaclesEnv(config_file=tmp_path / "no-such.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("max_steps = [")
    with pytest.raises(ValueError, match="bad.toml"):
        veer.KukaDynamicObstaclesEnv(config_file=bad)


@pytest.mark.parametrize(
    "action",
    [np.zeros(6), np.zeros((7, 1)), np.full(7, np.nan), np.array([0, 0, 0, np.inf, 0, 0, 0])],
)
def test_bad_actions_are_value_errors_and_leave_the_state(action):
    env = veer.KukaDynamicObstaclesEnv()
    obs0, _ = env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(action)
    obs1, *_ = env.step(np.zeros(7))
    ref = veer.KukaDynamicObstaclesEnv()
    ref.reset(seed=0)
    np.testing.assert_array_equal(obs1, ref.step(np.zeros(7))[0])


@pytest.mark.parametrize("seed", [-1, 2**64, 1.5, "0", True])
def test_bad_seeds_are_value_errors(seed):
    with pytest.raises(ValueError, match="seed"):
        veer.KukaDynamicObstaclesEnv().reset(seed=seed)


def test_render_returns_an_rgb_frame_of_the_scene():
    env = veer.KukaDynamicObstaclesEnv(
        guidance="rrt", render_mode="rgb_array", render_width=160, render_height=120
    )
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10
    env.step(np.ones(7))
    assert not np.array_equal(frame, env.render())


def test_record_video_wrapper_writes_a_video(tmp_path):
    pytest.importorskip("moviepy")
    env = gym.wrappers.RecordVideo(
        veer.KukaDynamicObstaclesEnv(render_mode="rgb_array"), str(tmp_path)
    )
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
    env.close()
    assert list(tmp_path.glob("*.mp4"))


def test_the_dynamic_family_by_name_draws_a_scene_per_seed():
    env = veer.KukaDynamicObstaclesEnv(scenario="dynamic", guidance="rrt")
    assert env.config["family"]["spheres"] == [1, 4]
    assert env.config["observation"] == "dynamic"
    # q, target, reference point, then 4 slots of mask, centre and velocity
    assert env.observation_space.shape == (7 + 3 + 3 + 4 * 7,)
    obs, _ = env.reset(seed=5)
    assert env.observation_space.contains(obs)
    masks = obs[13::7]
    assert 1 <= masks.sum() <= 4 and set(np.unique(masks)) <= {0.0, 1.0}
    again, _ = env.reset(seed=5)
    assert np.array_equal(obs, again)
    other, _ = env.reset(seed=6)
    assert not np.array_equal(obs[7:10], other[7:10]), "another seed, another target"
    # Through `make`, so the checker also tests the render modes through the env's spec.
    env = gym.make(
        veer.ENV_ID, scenario="dynamic", guidance="rrt", render_mode="rgb_array"
    ).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


def test_the_geometry_is_named_and_chosen():
    assert veer.KukaDynamicObstaclesEnv().config["geometry"] == "fitted"
    env = veer.KukaDynamicObstaclesEnv(geometry="primitives")
    assert env.config["geometry"] == "primitives"
    with pytest.raises(ValueError, match="geometry"):
        veer.KukaDynamicObstaclesEnv(geometry="clouds")
    with pytest.raises(ValueError, match="preset"):
        veer.KukaDynamicObstaclesEnv(scenario="moon")
