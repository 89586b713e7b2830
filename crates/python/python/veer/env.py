"""The arm scene as a ``gymnasium.Env``."""

from __future__ import annotations

import json
from typing import Any, Mapping, Optional

import gymnasium as gym
import numpy as np

from . import _veer
from ._config import PathLike, box_spaces, check_seed, resolve_config


class KukaDynamicObstaclesEnv(gym.Env):
    """A KUKA iiwa reaches a fixed target while two spheres sweep across its way (the paper's
    scene), stepped in Rust.

    Observation: ``float32``, the paper's 14-D state (joint positions, ``t / t_max``, the two
    sphere centres) or the extended one. Action: ``float32`` in ``[-1, 1]^7``, scaled to joint
    velocities. ``terminated`` on success or collision, ``truncated`` at the time limit. ``info``
    has every reward term (``reward_position``, ... ``reward_success``; they sum to the reward),
    the distances, ``success``/``is_success`` and ``collision``.

    The scenario is the preset ``scenario`` (``"paper"``, the default, or ``"dynamic"``) changed by
    ``config_file`` (TOML or JSON), then by
    ``config`` (a dict of ``ArmEnvConfig`` fields), then by ``guidance``, ``observation`` and ``geometry``; see
    :func:`veer.resolve_config`. A bad field or action raises ``ValueError``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 24}

    def __init__(
        self,
        config: Optional[Mapping[str, Any]] = None,
        *,
        scenario: Optional[str] = None,
        config_file: Optional[PathLike] = None,
        guidance: Optional[str] = None,
        observation: Optional[str] = None,
        geometry: Optional[str] = None,
        render_mode: Optional[str] = None,
        render_width: int = 480,
        render_height: int = 360,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = resolve_config(
            config,
            scenario=scenario,
            config_file=config_file,
            guidance=guidance,
            observation=observation,
            geometry=geometry,
        )
        self._env = _veer.Env(json.dumps(self.config))
        self.observation_space, self.action_space = box_spaces(self._env.bounds())
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config["dt_s"])}
        self.render_mode = render_mode
        self.render_width = int(render_width)
        self.render_height = int(render_height)
        self._act_shape = self.action_space.shape
        self._seeded = False

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Starts an episode. ``seed`` reseeds every random stream of the scene (obstacle
        phase, action noise, planner); without one the next seed comes from the scene's own
        stream, itself seeded from ``np_random`` on the first reset."""
        seed = check_seed(seed)
        super().reset(seed=seed)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; the scene takes none")
        if seed is None and not self._seeded:
            seed = int(self.np_random.integers(0, 2**63))
        self._seeded = True
        return self._env.reset(seed)

    def step(self, action):
        """Applies one action; returns ``(obs, reward, terminated, truncated, info)``."""
        if type(action) is not np.ndarray or action.dtype != np.float32 or action.ndim != 1:
            action = np.asarray(action, dtype=np.float32)
            if action.shape != self._act_shape:
                raise ValueError(f"action has shape {action.shape}, expected {self._act_shape}")
        return self._env.step(action)

    def episode(self) -> dict:
        """The episode so far: return, steps, success, collision, closest approach, path
        length, whether the guidance planned."""
        return self._env.episode()

    def render(self):
        """``rgb_array``: the scene as a ``(render_height, render_width, 3)`` ``uint8`` array."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        return self._env.render(self.render_width, self.render_height)
