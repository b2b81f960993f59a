"""Localisation noise: the robot's believed pose drifts from its true pose as it flies.

Odometry-based state estimates (visual-inertial odometry without loop closure) collect
error with distance travelled. This models it as a random walk in the difference
between the true and the believed pose: after every stretch of ``L`` metres flown (in
the believed frame) each position axis of the offset moves by a Gaussian of standard
deviation ``position_sigma_m * sqrt(L)`` and the yaw by one of ``yaw_sigma_rad *
sqrt(L)``; a turn in place adds none. After ``L`` metres in total the offset's standard
deviation per axis is thus ``sigma * sqrt(L)``.

The mission plans and maps in the believed frame; the world is sensed, and collisions
are checked, along the true path (:class:`PoseDrift` converts). All draws come from the
mission's seeded Generator; with the noise off nothing is drawn.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ipp3d.config import Config, require
from ipp3d.world.metric import metric_length
from ipp3d.world.pose import Pose, wrap_yaw


@dataclasses.dataclass(frozen=True)
class LocalisationConfig(Config):
    """How fast the believed pose drifts from the true one (off by default)."""

    position_sigma_m: float = 0.0
    """Position drift per axis, in metres per square-root metre flown: the standard
    deviation of the error after ``L`` metres is ``position_sigma_m * sqrt(L)`` (0.05
    gives 0.5 m after 100 m, about 0.5 % of the distance flown)."""
    yaw_sigma_rad: float = 0.0
    """Heading drift in radians per square-root metre flown (0.005 gives 0.05 rad,
    about 3 degrees, after 100 m)."""
    clearance_sigmas: float = 0.0
    """Extra clearance from known obstacles, in standard deviations of the position
    drift: after ``L`` metres flown the dynamic graph keeps ``margin_voxels`` plus
    ``clearance_sigmas * position_sigma_m * sqrt(L)`` metres (in whole voxels, at most
    :data:`MAX_EXTRA_CLEARANCE_VOXELS`) from them, as a robot inflates its map by its
    estimator's reported uncertainty. The robot knows the drift's rate, never the drift
    itself. 0 (the default) keeps the margin fixed."""

    def __post_init__(self) -> None:
        require(self.position_sigma_m >= 0, "position_sigma_m must be >= 0")
        require(self.yaw_sigma_rad >= 0, "yaw_sigma_rad must be >= 0")
        require(
            math.isfinite(self.clearance_sigmas) and self.clearance_sigmas >= 0,
            "clearance_sigmas must be a finite number >= 0",
        )

    @property
    def enabled(self) -> bool:
        """Whether the pose drifts at all."""
        return self.position_sigma_m > 0 or self.yaw_sigma_rad > 0


MAX_EXTRA_CLEARANCE_VOXELS = 8
"""Most voxels ``clearance_sigmas`` adds to the graph's margin: beyond it the robot would
see every gap between trees closed and could only hover."""

DRIFT_LEVELS: dict[str, dict[str, float]] = {
    "none": {},
    "moderate": {"position_sigma_m": 0.05, "yaw_sigma_rad": 0.003},
    "strong": {"position_sigma_m": 0.15, "yaw_sigma_rad": 0.01},
}
"""The pose drift of the measured noise levels (fields of :class:`LocalisationConfig`):
after 500 m (a budget-10 mission at 50 m per unit) moderate drifts about 1.1 m and
0.07 rad per axis, strong 3.4 m and 0.22 rad."""


class PoseDrift:
    """The offset between the true and the believed pose, advanced per metre flown.

    ``scale`` is the metres per workspace unit along x, y, z
    (:func:`~ipp3d.world.metric.metres_per_unit`). True positions are kept inside the
    workspace box ``[0, upper]`` (default the unit cube): the world ends there.
    """

    def __init__(
        self,
        config: LocalisationConfig,
        scale: np.ndarray,
        rng: np.random.Generator,
        upper: np.ndarray | None = None,
    ) -> None:
        self.config = config
        self.scale = np.asarray(scale, dtype=np.float64).reshape(3)
        self.upper = np.ones(3) if upper is None else np.asarray(upper, dtype=np.float64)
        self.rng = rng
        self.offset = np.zeros(3)
        """True minus believed position (workspace units)."""
        self.yaw_offset = 0.0
        """True minus believed yaw (radians)."""
        self.flown_m = 0.0
        """Metres flown so far in the believed frame."""

    def fly(self, displacement: np.ndarray) -> None:
        """Advance the drift by a believed displacement (workspace units)."""
        length = float(metric_length(displacement, self.scale))
        if length <= 0.0:
            return
        self.flown_m += length
        root = math.sqrt(length)
        cfg = self.config
        if cfg.position_sigma_m > 0:
            step_m = self.rng.normal(0.0, cfg.position_sigma_m * root, size=3)
            self.offset = self.offset + step_m / self.scale
        if cfg.yaw_sigma_rad > 0:
            self.yaw_offset += float(self.rng.normal(0.0, cfg.yaw_sigma_rad * root))

    def true_pose(self, believed: Pose) -> Pose:
        """Where the robot really is when it believes it is at ``believed``."""
        p = np.clip(believed.position + self.offset, 0.0, self.upper)
        return Pose(float(p[0]), float(p[1]), float(p[2]), wrap_yaw(believed.yaw + self.yaw_offset))

    def clearance_voxels(self, voxels_per_m: float) -> int:
        """Voxels of extra clearance the drift's reported uncertainty asks for now
        (``LocalisationConfig.clearance_sigmas``)."""
        cfg = self.config
        metres = cfg.clearance_sigmas * cfg.position_sigma_m * math.sqrt(self.flown_m)
        return min(math.ceil(metres * voxels_per_m - 1e-9), MAX_EXTRA_CLEARANCE_VOXELS)

    @property
    def position_error_m(self) -> float:
        """Distance in metres between the true and the believed position now."""
        return float(metric_length(self.offset, self.scale))
