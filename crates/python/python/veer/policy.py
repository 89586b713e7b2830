"""A trained policy outside training: ``veer.load_policy(path).predict(obs)``, in
Stable-Baselines3's shape and return convention, run in Rust with no learning library."""

from __future__ import annotations

import json
import os
from typing import Any, Optional, Tuple

import numpy as np

from . import _veer
from ._config import PathLike, box_spaces


class Policy:
    """The deterministic actor of a run trained by veer (SAC or DDPG): ``tanh`` of the actor's
    mean, scaled to the action space, the same bits as ``veer eval``.

    Load a run folder, its ``model/`` folder, or an ONNX file written by ``veer export``.
    ``env_config`` is the scene it was trained on (from the run's ``config.toml`` or the
    file's metadata); :meth:`make_env` builds it.
    """

    def __init__(self, path: PathLike):
        self._policy = _veer.Policy(os.fspath(path))
        self.observation_space, self.action_space = box_spaces(self._policy.bounds())
        config = self._policy.env_config
        self.env_config: Optional[dict] = json.loads(config) if config else None

    @property
    def algo(self) -> str:
        """``"sac"`` or ``"ddpg"``."""
        return self._policy.algo

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> Tuple[np.ndarray, Any]:
        """The action for one observation (``obs_dim``) or a batch (``n x obs_dim``), and
        ``state`` unchanged (the policy has no recurrent state), as SB3's ``predict``. Only
        the deterministic action is available: ``deterministic=False`` raises
        ``ValueError``."""
        if not deterministic:
            raise ValueError(
                "a loaded veer policy gives its deterministic action only; "
                "train with veer to sample from it"
            )
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        rows = obs.reshape(1, -1) if single else obs
        dim = self.observation_space.shape[0]
        if rows.ndim != 2 or rows.shape[1] != dim:
            raise ValueError(f"observation of shape {obs.shape}, expected ({dim},) or (n, {dim})")
        actions = self._policy.act(np.ascontiguousarray(rows))
        return (actions[0] if single else actions), state

    def make_env(self, **kwargs: Any):
        """The scene the policy was trained on, as a :class:`veer.KukaDynamicObstaclesEnv`
        (``kwargs`` go to its constructor)."""
        from .env import KukaDynamicObstaclesEnv

        if self.env_config is None:
            raise ValueError(f"{self._policy.source} does not say which scene it was trained on")
        return KukaDynamicObstaclesEnv(config=self.env_config, **kwargs)

    def __repr__(self) -> str:
        return f"veer.Policy({self._policy.source!r}, algo={self.algo!r})"


def load_policy(path: PathLike) -> Policy:
    """A trained policy from a run folder, its ``model/`` folder, or a ``veer export`` ONNX
    file."""
    return Policy(path)


def export_onnx(run: PathLike, path: PathLike) -> None:
    """Writes the run folder ``run``'s deterministic actor to ``path`` as ONNX (observation in,
    action in ``[-1, 1]`` out), with the scene's metadata, as ``veer export`` does."""
    _veer.export_onnx(os.fspath(run), os.fspath(path))
