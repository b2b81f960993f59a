"""Metric (SI) quantities of a flown path for scenarios that carry a ``metric_scale``.

The planner works in the unit cube; a scenario may stretch it anisotropically (the
realistic orchard is 95 m x 95 m x 18 m), so a path's length in metres is the sum of its
segments with each axis scaled separately, not the unit length times one factor.
Flight time assumes the UAV flies every segment at constant speed and turns in place
instantly (yaw changes add budget but no time).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ipp3d.world.pose import Pose

UAV_SPEED_M_S = 2.0
"""Cruise speed of the UAV in the paper's realistic simulation (Sec. IV-E)."""


def metric_path_length(path: Sequence[Pose] | np.ndarray, metric_scale: Sequence[float]) -> float:
    """Length in metres of the polyline through ``path`` (poses or ``n x >=3`` positions).

    ``metric_scale`` gives the metres per unit along x, y and z.
    """
    points = np.asarray([tuple(p)[:3] for p in path], dtype=np.float64).reshape(-1, 3)
    if points.shape[0] < 2:
        return 0.0
    scale = np.asarray(metric_scale, dtype=np.float64).reshape(3)
    steps = np.diff(points, axis=0) * scale
    return float(np.linalg.norm(steps, axis=1).sum())


def flight_time_s(length_m: float, speed_m_s: float = UAV_SPEED_M_S) -> float:
    """Seconds to fly ``length_m`` metres at ``speed_m_s``."""
    if speed_m_s <= 0:
        raise ValueError(f"speed must be > 0, got {speed_m_s}")
    return float(length_m) / speed_m_s
