"""veer: the KUKA iiwa dynamic-obstacle scene of the SAC + RRT paper, stepped in Rust.

>>> import gymnasium as gym, veer
>>> env = gym.make("veer/KukaDynamicObstacles-v0", guidance="rrt")
>>> obs, info = env.reset(seed=0)
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

``veer.KukaDynamicObstaclesVectorEnv`` steps many copies in Rust with the GIL released
(``gym.make_vec("veer/KukaDynamicObstacles-v0", num_envs=64)``); ``veer.sb3.VeerVecEnv`` is
the same as a Stable-Baselines3 ``VecEnv``. ``veer.load_policy(run).predict(obs)`` runs a
trained policy (SB3's convention), ``veer.export_onnx(run, path)`` exports it.
"""

import gymnasium as _gym

from ._config import resolve_config
from ._veer import __version__
from .env import KukaDynamicObstaclesEnv
from .policy import Policy, export_onnx, load_policy
from .vector import KukaDynamicObstaclesVectorEnv

ENV_ID = "veer/KukaDynamicObstacles-v0"

if ENV_ID not in _gym.registry:
    _gym.register(
        id=ENV_ID,
        entry_point="veer.env:KukaDynamicObstaclesEnv",
        vector_entry_point="veer.vector:KukaDynamicObstaclesVectorEnv",
        # The scene truncates itself at `max_steps` (200 by default).
        max_episode_steps=None,
    )

__all__ = [
    "ENV_ID",
    "KukaDynamicObstaclesEnv",
    "KukaDynamicObstaclesVectorEnv",
    "Policy",
    "export_onnx",
    "load_policy",
    "resolve_config",
    "__version__",
]
