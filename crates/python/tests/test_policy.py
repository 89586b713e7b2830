"""A trained policy from Python: ``veer.load_policy(run).predict`` against ``veer eval``'s
actions, and ONNX Runtime on ``veer.export_onnx``'s file against ``predict``."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

import veer

ROOT = Path(__file__).resolve().parents[3]
# The main command's committed result run: its model and what `veer eval --actions` recorded
# (8 episodes from seed 2,000,000).
RUN = next((ROOT / "docs/results/main-policy").glob("sac_rrt_demo_bc_fixedref__*"))


def recorded():
    return [json.loads(line) for line in (RUN / "eval_actions.jsonl").read_text().splitlines()]


def episodes(policy, env, seeds):
    """Runs ``policy`` on ``env`` from each seed; yields (observations, actions, outcome)."""
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        observations, actions = [], []
        while True:
            action, _ = policy.predict(obs, deterministic=True)
            observations.append(obs)
            actions.append(action)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                yield np.array(observations), np.array(actions), info
                break


def test_predict_reproduces_veer_eval_bit_for_bit():
    policy = veer.load_policy(RUN)
    assert policy.algo == "sac"
    env = policy.make_env()
    assert env.observation_space.shape == policy.observation_space.shape
    rec = recorded()
    for r, (_, actions, info) in zip(rec, episodes(policy, env, [r["seed"] for r in rec])):
        want = np.array(r["actions"], dtype=np.float32)
        assert actions.shape == want.shape, r["seed"]
        assert np.array_equal(actions, want), f"seed {r['seed']}"
        assert info["success"] == (r["outcome"] == "success")


def test_predict_takes_one_observation_or_a_batch_in_sb3s_convention():
    policy = veer.load_policy(RUN / "model")
    obs = policy.observation_space.sample()
    one, state = policy.predict(obs)
    assert state is None and one.shape == policy.action_space.shape and one.dtype == np.float32
    batch, _ = policy.predict(np.stack([obs, obs, obs]))
    assert batch.shape == (3,) + policy.action_space.shape
    assert np.array_equal(batch[1], one)
    with pytest.raises(ValueError, match="expected"):
        policy.predict(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="deterministic"):
        policy.predict(obs, deterministic=False)
    with pytest.raises(ValueError, match="non-finite"):
        policy.predict(np.full_like(obs, np.nan))
    with pytest.raises(ValueError, match="no actor"):
        veer.load_policy(RUN / "nowhere")


def test_onnx_runtime_reproduces_predict_to_1e_5_on_1000_real_observations(tmp_path):
    # CI installs ONNX Runtime; elsewhere the test is skipped without it.
    if os.environ.get("VEER_REQUIRE_PYTHON") == "1":
        import onnxruntime as ort
    else:
        ort = pytest.importorskip("onnxruntime")
    path = tmp_path / "policy.onnx"
    veer.export_onnx(RUN, path)
    policy = veer.load_policy(RUN)
    env = policy.make_env()
    obs = np.concatenate(
        [o for o, _, _ in episodes(policy, env, range(3_000_000, 3_000_008))]
    )[:1000]
    assert len(obs) == 1000
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    meta = session.get_modelmeta().custom_metadata_map
    assert float(meta["veer.control_period_s"]) == pytest.approx(1 / 24)
    fields = json.loads(meta["veer.observation"])
    assert sum(f["len"] for f in fields) == obs.shape[1] and fields[0]["unit"] == "rad"
    (onnx_actions,) = session.run(None, {"observation": obs})
    # The action space is [-1, 1]: the exported output is the action itself.
    want, _ = policy.predict(obs)
    assert np.max(np.abs(onnx_actions - want)) <= 1e-5
    # The file `veer export` wrote for the committed run gives the same.
    committed = ort.InferenceSession(str(RUN / "policy.onnx"), providers=["CPUExecutionProvider"])
    (committed_actions,) = committed.run(None, {"observation": obs})
    assert np.max(np.abs(committed_actions - want)) <= 1e-5
    # The ONNX file loads back as a policy too, with its scene.
    again = veer.load_policy(path)
    assert again.env_config == policy.env_config
    assert np.array_equal(again.predict(obs)[0], want)
