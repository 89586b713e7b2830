"""Scenario resolution shared by the single and vectorised environments."""

from __future__ import annotations

import json
import math
import os
from typing import Any, Mapping, Optional, Tuple, Union

import numpy as np
from gymnasium import spaces

from . import _veer

PathLike = Union[str, "os.PathLike[str]"]


def resolve_config(
    config: Optional[Mapping[str, Any]] = None,
    *,
    scenario: Optional[str] = None,
    config_file: Optional[PathLike] = None,
    guidance: Optional[str] = None,
    observation: Optional[str] = None,
    geometry: Optional[str] = None,
) -> dict:
    """Returns the full scenario (every ``ArmEnvConfig`` field) as a dict.

    Starts from the preset ``scenario`` (``"paper"``, the default, or ``"dynamic"``: random
    targets and spheres on paths no plan foresees), then applies ``config_file`` (TOML or JSON),
    then ``config``
    (a dict of the same fields; nested tables are merged field by field), then the shortcuts
    ``guidance`` (``"none"``, ``"rrt"``, ``"space_time"``, ``"replan"``, ``"residual"``) and
    ``observation`` (``"paper"`` or ``"extended"``) and ``geometry`` (``"fitted"``,
    ``"primitives"`` or ``"hulls"``; unset, the robot's own: fitted for the built-in iiwa, the
    URDF's shapes for a file). The result names the geometry. Raises ``ValueError`` naming the
    field for an unknown field or a value out of range.
    """
    overrides = dict(config or {})
    _check_finite(overrides, "")
    if guidance is not None:
        overrides.setdefault("guidance", {})["mode"] = str(guidance)
    if observation is not None:
        overrides["observation"] = str(observation)
    if geometry is not None:
        if str(geometry) not in GEOMETRIES:
            raise ValueError(f"geometry must be one of {', '.join(GEOMETRIES)}, got {geometry!r}")
        overrides["geometry"] = str(geometry)
    path = None if config_file is None else os.fspath(config_file)
    return json.loads(
        _veer.resolve_config(path, json.dumps(overrides, allow_nan=False), scenario)
    )


#: The collision geometries `geometry=` takes (`ModelGeometry` in Rust; `convex_hulls` is an
#: alias of `hulls`).
GEOMETRIES = ("fitted", "primitives", "hulls", "convex_hulls")


def _check_finite(value: Any, field: str) -> None:
    """JSON has no NaN or infinity: name the field that holds one."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"invalid config field `{field}`: must be finite, got {value}")
    if isinstance(value, Mapping):
        for k, v in value.items():
            _check_finite(v, f"{field}.{k}" if field else str(k))
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_finite(v, f"{field}[{i}]")


def check_seed(seed: Any) -> Optional[int]:
    """A seed is ``None`` or an integer in ``[0, 2**64)``."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int) and not hasattr(seed, "__index__"):
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    if not 0 <= seed < 2**64:
        raise ValueError(f"seed must be in [0, 2**64), got {seed}")
    return seed


def box_spaces(bounds) -> Tuple[spaces.Box, spaces.Box]:
    """The observation and action spaces (``float32`` Gymnasium boxes) of the Rust side's
    ``bounds()``: observation low, high, action low, high."""
    obs_lo, obs_hi, act_lo, act_hi = bounds

    def box(lo, hi) -> spaces.Box:
        return spaces.Box(np.array(lo, np.float32), np.array(hi, np.float32), dtype=np.float32)

    return box(obs_lo, obs_hi), box(act_lo, act_hi)
