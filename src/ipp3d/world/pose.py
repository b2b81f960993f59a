"""Robot pose: position in the unit cube plus camera yaw."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

TWO_PI = 2.0 * math.pi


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


def same_yaw(a: float, b: float, tol: float = 1e-6) -> bool:
    """Whether two yaws are the same direction (circularly)."""
    d = abs(wrap_yaw(a) - wrap_yaw(b))
    return min(d, TWO_PI - d) <= tol
