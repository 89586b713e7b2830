"""The vectorised scene as a Stable-Baselines3 ``VecEnv`` (needs ``stable-baselines3``)."""

from __future__ import annotations

import time
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from ._config import PathLike, resolve_config
from .env import KukaDynamicObstaclesEnv
from .vector import BatchCore


class VeerVecEnv(VecEnv):
    """``num_envs`` copies of the scene stepped together in Rust, with Stable-Baselines3's
    semantics: an ending step returns the next episode's first observation, ``dones`` is
    ``terminated or truncated``, and each ended copy's info has ``terminal_observation``,
    ``TimeLimit.truncated`` and ``is_success``. Seeds: ``seed(s)`` seeds copy ``i`` with
    ``s + i`` at the next ``reset()``.

    Build it like :class:`veer.KukaDynamicObstaclesEnv` (``config``, ``config_file``,
    ``guidance``, ``observation``, ``geometry``), plus ``num_envs`` and ``threads`` (0: every core).
    """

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
    ):
        self.config = resolve_config(
            config,
            scenario=scenario,
            config_file=config_file,
            guidance=guidance,
            observation=observation,
            geometry=geometry,
        )
        self._core = BatchCore(self.config, num_envs, threads, same_step=True)
        one = KukaDynamicObstaclesEnv(self.config)
        super().__init__(self._core.num_envs, one.observation_space, one.action_space)
        self._actions = None
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._t0 = time.time()

    def reset(self) -> np.ndarray:
        seeds = list(self._seeds)
        obs = self._core.reset(seeds if any(s is not None for s in seeds) else None)
        self._reset_seeds()
        self._reset_options()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rew, term, trunc, final, succ, coll, dmin, _ = self._core.step(self._actions)
        dones = term | trunc
        self._returns += rew
        self._lengths += 1
        infos: list = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i] = {
                "terminal_observation": final[i].copy(),
                "TimeLimit.truncated": bool(trunc[i] and not term[i]),
                "is_success": bool(succ[i]),
                "collision": bool(coll[i]),
                "min_distance_m": float(dmin[i]),
                "episode": {
                    "r": float(self._returns[i]),
                    "l": int(self._lengths[i]),
                    "t": round(time.time() - self._t0, 6),
                },
            }
            self._returns[i] = 0.0
            self._lengths[i] = 0
        return obs.copy(), rew.astype(np.float32), dones.copy(), infos

    def close(self) -> None:
        self._core = None

    def get_attr(self, attr_name: str, indices=None) -> list:
        if attr_name == "render_mode":
            return [None for _ in self._indices(indices)]
        value = getattr(self, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"VeerVecEnv copies have no settable attribute {attr_name!r}")

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        raise AttributeError(f"VeerVecEnv copies have no method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list:
        return [False for _ in self._indices(indices)]

    def _indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
