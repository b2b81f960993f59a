"""Pinhole depth camera with ray-cast, view-dependent occlusion (SPEC section 2)."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from ipp3d.config import Config, require
from ipp3d.sensing.raycast import cast_rays
from ipp3d.world.pose import Pose
from ipp3d.world.voxels import FREE
from ipp3d.world.world import World


@dataclasses.dataclass(frozen=True)
class SensorConfig(Config):
    """Camera model: field of view, range, ray density and occlusion mode."""

    fov_h_deg: float = 90.0
    """Horizontal field of view in degrees."""
    fov_v_deg: float = 90.0
    """Vertical field of view in degrees (pitch is 0: the camera looks level)."""
    max_range: float = 0.24
    """Detection range in workspace units (24 % of the workspace size)."""
    rays_per_axis: int = 48
    """Rays per image axis; 48 keeps ray spacing under a voxel out to full range."""
    occlusion: bool = True
    """Rays stop at the first occupied voxel. ``False`` sees through everything within
    range and field of view, like the reference implementation."""

    def __post_init__(self) -> None:
        require(0 < self.fov_h_deg < 180, "fov_h_deg must be in (0, 180)")
        require(0 < self.fov_v_deg < 180, "fov_v_deg must be in (0, 180)")
        require(0 < self.max_range <= 2.0, "max_range must be in (0, 2]")
        require(2 <= self.rays_per_axis <= 512, "rays_per_axis must be in [2, 512]")


class Observation(NamedTuple):
    """What one camera shot saw."""

    pose: Pose
    """Where the shot was taken."""
    visible: np.ndarray
    """Ids of all targets hit by a ray (int64), new or not."""


class Camera:
    """Ray-casting camera bound to a true world; writes what it sees into a belief grid."""

    def __init__(self, config: SensorConfig, world: World) -> None:
        self.config = config
        self.world = world
        n = config.rays_per_axis
        u = np.linspace(-1.0, 1.0, n) * math.tan(math.radians(config.fov_h_deg) / 2)
        v = np.linspace(-1.0, 1.0, n) * math.tan(math.radians(config.fov_v_deg) / 2)
        uu, vv = np.meshgrid(u, v, indexing="ij")
        # camera frame: forward (1, 0, 0), left (0, 1, 0), up (0, 0, 1)
        local = np.stack([np.ones_like(uu), uu, vv], axis=-1).reshape(-1, 3)
        self._local = local / np.linalg.norm(local, axis=1, keepdims=True)
        self._dirs = np.empty_like(self._local)
        self._stamp = np.zeros(max(world.n_targets, 1), dtype=np.int64)
        self._hits = np.empty(max(world.n_targets, 1), dtype=np.int64)
        self._shots = 0

    def ray_directions(self, yaw: float) -> np.ndarray:
        """Unit ray directions (``M x 3``) for a camera with the given yaw.

        Returns the camera's scratch buffer (no allocation per shot): copy it to keep it.
        """
        c, s = math.cos(yaw), math.sin(yaw)
        loc = self._local
        d = self._dirs
        d[:, 0] = c * loc[:, 0] - s * loc[:, 1]
        d[:, 1] = s * loc[:, 0] + c * loc[:, 1]
        d[:, 2] = loc[:, 2]
        return d

    def observe(self, pose: Pose, belief: np.ndarray) -> Observation:
        """Take one shot from ``pose``: update ``belief`` in place, return the targets seen."""
        self._shots += 1
        dirs = self.ray_directions(pose.yaw)
        n = cast_rays(
            self.world.labels,
            self.world.target_index,
            belief,
            np.array((pose.x, pose.y, pose.z)),
            dirs,
            self.config.max_range,
            self.config.occlusion,
            FREE,
            self._stamp,
            self._shots,
            self._hits,
        )
        return Observation(pose, self._hits[:n].copy())
