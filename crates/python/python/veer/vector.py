"""Many copies of the arm scene stepped in Rust, as a ``gymnasium.vector.VectorEnv``."""

from __future__ import annotations

import json
from typing import Any, Mapping, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import _veer
from ._config import PathLike, check_seed, resolve_config
from .env import KukaDynamicObstaclesEnv


class BatchCore:
    """The Rust batch and NumPy views of what it returns (shared by the Gymnasium and the
    Stable-Baselines3 forms)."""

    def __init__(self, config: dict, num_envs: int, threads: int, same_step: bool):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.batch = _veer.Batch(json.dumps(config), int(num_envs), int(threads), same_step)
        self.num_envs = self.batch.num_envs
        self.obs_dim = self.batch.obs_dim
        self.act_dim = self.batch.act_dim

    def reset(self, seeds: Optional[Sequence[Optional[int]]]) -> np.ndarray:
        return self.batch.reset(None if seeds is None else list(seeds))

    def step(self, actions) -> tuple:
        """``(obs, rewards, terminated, truncated, final_obs, success, collision,
        min_distance_m, target_distance_m)``, NumPy arrays with one row per copy."""
        a = np.asarray(actions, dtype=np.float32)
        if a.shape != (self.num_envs, self.act_dim):
            raise ValueError(
                f"actions have shape {a.shape}, expected {(self.num_envs, self.act_dim)}"
            )
        return self.batch.step(a)


def seeds_for(seed: Union[None, int, Sequence[Optional[int]]], num_envs: int, draw) -> list:
    """Gymnasium's convention: an integer ``s`` seeds copy ``i`` with ``s + i``; a list gives
    each copy its own; ``None`` lets each copy continue its stream (``draw()`` seeds the first
    reset)."""
    if seed is None:
        base = draw()
        return [None] * num_envs if base is None else [base + i for i in range(num_envs)]
    if isinstance(seed, (list, tuple)):
        if len(seed) != num_envs:
            raise ValueError(f"{len(seed)} seeds for {num_envs} environments")
        return [check_seed(s) for s in seed]
    base = check_seed(seed)
    return [check_seed(base + i) for i in range(num_envs)]


class KukaDynamicObstaclesVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of :class:`veer.KukaDynamicObstaclesEnv`, stepped together in Rust on
    ``threads`` threads (0: every core) with the GIL released; observations, rewards and flags
    come back as NumPy arrays.

    ``autoreset_mode``: ``NEXT_STEP`` (Gymnasium's default: the step after an episode ends
    resets that copy) or ``SAME_STEP`` (the ending step returns the next episode's first
    observation, the last one is in ``info["final_obs"]``). ``info`` holds per-copy arrays
    ``success``, ``collision``, ``min_distance_m`` and ``target_distance_m``, each with its
    ``_``-mask.
    """

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        config: Optional[Mapping[str, Any]] = None,
        *,
        scenario: Optional[str] = None,
        config_file: Optional[PathLike] = None,
        guidance: Optional[str] = None,
        observation: Optional[str] = None,
        geometry: Optional[str] = None,
        threads: int = 0,
        autoreset_mode: Union[str, AutoresetMode] = AutoresetMode.NEXT_STEP,
        render_mode: Optional[str] = None,
        render_width: int = 480,
        render_height: int = 360,
    ):
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode must be NEXT_STEP or SAME_STEP")
        self.config = resolve_config(
            config,
            scenario=scenario,
            config_file=config_file,
            guidance=guidance,
            observation=observation,
            geometry=geometry,
        )
        self._core = BatchCore(self.config, num_envs, threads, mode == AutoresetMode.SAME_STEP)
        self.num_envs = self._core.num_envs
        one = KukaDynamicObstaclesEnv(self.config, render_mode=render_mode)
        self._render_size = (int(render_width), int(render_height))
        self.single_observation_space = one.observation_space
        self.single_action_space = one.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.render_mode = render_mode
        self._mode = mode
        self._seeded = False
        self._all = np.ones(self.num_envs, dtype=np.bool_)

    def reset(self, *, seed=None, options: Optional[dict] = None):
        """Resets every copy; see :func:`seeds_for` for ``seed``."""
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; the scene takes none")
        if isinstance(seed, int) or seed is None:
            super().reset(seed=check_seed(seed) if seed is not None else None)

        def draw():
            return None if self._seeded else int(self.np_random.integers(0, 2**62))

        seeds = seeds_for(seed, self.num_envs, draw)
        self._seeded = True
        return self._core.reset(seeds), {}

    def step(self, actions):
        """Steps every copy; returns ``(obs, rewards, terminations, truncations, info)``."""
        obs, rew, term, trunc, final, succ, coll, dmin, dtarget = self._core.step(actions)
        info = {
            "success": succ,
            "_success": self._all,
            "collision": coll,
            "_collision": self._all,
            "min_distance_m": dmin,
            "_min_distance_m": self._all,
            "target_distance_m": dtarget,
            "_target_distance_m": self._all,
        }
        if self._mode == AutoresetMode.SAME_STEP:
            ended = term | trunc
            if ended.any():
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in np.flatnonzero(ended):
                    final_obs[i] = final[i].copy()
                info["final_obs"] = final_obs
                info["_final_obs"] = ended
        return obs, rew, term, trunc, info

    def render(self):
        """``rgb_array``: a tuple with each copy's picture, ``(render_height, render_width, 3)``
        ``uint8`` (as ``SyncVectorEnv`` returns them)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        w, h = self._render_size
        return tuple(self._core.batch.render(i, w, h) for i in range(self.num_envs))

    def close_extras(self, **kwargs):
        self._core = None
