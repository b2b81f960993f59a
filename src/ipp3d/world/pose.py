"""Robot pose: position in the unit cube plus camera yaw."""

from __future__ import annotations

import math
from typing import NamedTuple, overload

import numpy as np

TWO_PI = 2.0 * math.pi
YAW_TOL = 1e-6
"""Two yaws closer than this (radians, circularly) are the same heading: a smaller
difference is float noise, never a turn that costs ``graph.yaw_cost``."""


class Pose(NamedTuple):
    """A robot pose ``(x, y, z, yaw)``; yaw 0 looks along +x, pi/2 along +y."""

    x: float
    y: float
    z: float
    yaw: float

    @property
    def position(self) -> np.ndarray:
        """Position as a float64 array of shape ``(3,)``."""
        return np.array((self.x, self.y, self.z), dtype=np.float64)

    @classmethod
    def from_array(cls, a: np.ndarray | list[float] | tuple[float, ...]) -> Pose:
        """Build from four numbers; yaw is wrapped into ``[0, 2*pi)``."""
        x, y, z, yaw = (float(v) for v in a)
        return cls(x, y, z, wrap_yaw(yaw))


def wrap_yaw(yaw: float) -> float:
    """Wrap an angle into ``[0, 2*pi)``."""
    w = math.fmod(yaw, TWO_PI)
    if w < 0.0:
        w += TWO_PI
    return 0.0 if abs(w - TWO_PI) < 1e-12 else w


def yaw_gap(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """Circular distance between yaws, in ``[0, pi]`` (elementwise, broadcasting); exactly
    symmetric, as the remainder is taken of ``|a - b|``."""
    d = np.remainder(np.abs(np.subtract(a, b)), TWO_PI)
    return np.minimum(d, TWO_PI - d)


@overload
def yaw_changed(a: float, b: float) -> bool: ...
@overload
def yaw_changed(a: np.ndarray, b: np.ndarray | float) -> np.ndarray: ...
@overload
def yaw_changed(a: float, b: np.ndarray) -> np.ndarray: ...
def yaw_changed(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray | bool:
    """Whether going from yaw ``a`` to yaw ``b`` is a turn (more than ``YAW_TOL`` apart).

    The one definition of a turn (graph costs, the mission's accounting, every planner):
    a ``bool`` for two scalars, an elementwise boolean array otherwise, both from the
    same arithmetic so a scalar and a batched check never disagree.
    """
    if isinstance(a, float) and isinstance(b, float):
        d = abs(a - b) % TWO_PI  # yaw_gap's arithmetic, without the array overhead
        return bool(min(d, TWO_PI - d) > YAW_TOL)
    changed = yaw_gap(a, b) > YAW_TOL
    return bool(changed) if np.ndim(changed) == 0 else changed


def same_yaw(a: float, b: float) -> bool:
    """Whether two yaws are the same direction (circularly): not :func:`yaw_changed`."""
    return not yaw_changed(a, b)
