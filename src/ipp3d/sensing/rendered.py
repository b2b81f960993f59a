"""A rendered depth camera with an apple detector, mapping by log-odds fusion.

Where :class:`~ipp3d.sensing.camera.Camera` walks the true voxel grid and copies what it
sees, this camera renders the scenario's surfaces (:mod:`ipp3d.world.meshes`) with
Embree (:mod:`ipp3d.sensing.embree`): one ray per pixel of a ``width x height`` pinhole image gives

- a *range image*: the distance along the pixel's ray to the first surface (within
  ``max_range``; beyond it the pixel has no return), in metres in :attr:`Frame.range_m`;
- an *instance image*: the id of the apple each pixel shows, or
  :data:`NOT_A_TARGET` / :data:`NO_RETURN`.

An apple showing at least ``rendered.min_pixels`` pixels is detected, at the centroid of
its pixels' 3D points. The occupancy belief is built only from the range image: each
pixel's ray marks free space and its end point a surface in a log-odds grid
(:class:`~ipp3d.belief.logodds.LogOddsGrid`); the mission's uint8 belief gets the
thresholded state. Perception noise (``sensor.noise``, off by default) perturbs the
ranges, drops and adds detections and displaces them, drawing from the mission's
seeded Generator.

The camera is told the true pose (where it renders from) and the believed pose (where
the robot maps what it saw); :meth:`RenderedCamera.observe` takes one pose for both.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from ipp3d._jit_cache import jit
from ipp3d.belief.logodds import LogOddsGrid
from ipp3d.errors import ConfigError
from ipp3d.sensing.base import Reading
from ipp3d.sensing.camera import SensorConfig
from ipp3d.sensing.embree import RayScene
from ipp3d.world.meshes import scene_mesh
from ipp3d.world.metric import metres_per_unit
from ipp3d.world.pose import Pose
from ipp3d.world.world import World

NO_RETURN = -2
"""Instance id of a pixel whose ray hits nothing within range."""
_MIN_RANGE_FRACTION = 1e-6
"""Noisy ranges are kept at least this fraction of the true range (never negative)."""


class Frame(NamedTuple):
    """What the camera saw in its last shot."""

    range_m: np.ndarray
    """``height x width`` float32 range in metres along each pixel's ray (NaN: no return)."""
    instance: np.ndarray
    """``height x width`` int64 apple id per pixel (:data:`NOT_A_TARGET`, :data:`NO_RETURN`)."""
    detections_px: np.ndarray
    """``K x 2`` (row, column) image position of each detection (float)."""
    false: np.ndarray
    """``K`` bool: which detections matched no true apple."""


class RenderedCamera:
    """A pinhole depth camera with an apple detector, rendering the world's surfaces.

    A :class:`~ipp3d.sensing.base.Sensor`; its readings carry the detections (where the
    robot believes they are) and the true apples they matched. ``rng`` draws all
    perception noise (required when ``config.noise`` is on). Counters of the whole
    mission: :attr:`images`, :attr:`detections`, :attr:`false_detections`, :attr:`missed`.
    """

    def __init__(
        self, config: SensorConfig, world: World, rng: np.random.Generator | None = None
    ) -> None:
        if config.noise.enabled and rng is None:
            raise ConfigError("sensor.noise needs a random Generator (the mission's)")
        self.config = config
        self.world = world
        self.rng = rng
        rc = config.rendered
        self.mesh = scene_mesh(world.scenario, rc.mesh)
        self._scene = RayScene(self.mesh.vertices, self.mesh.faces, self.mesh.instance, rc.engine)
        self.width, self.height = rc.width, rc.height
        tan_h = math.tan(math.radians(config.fov_h_deg) / 2)
        tan_v = math.tan(math.radians(config.fov_v_deg) / 2)
        # pixel centres; columns run left to right (-y in the camera frame), rows top down
        u = ((np.arange(rc.width) + 0.5) / rc.width * 2.0 - 1.0) * tan_h
        v = ((np.arange(rc.height) + 0.5) / rc.height * 2.0 - 1.0) * tan_v
        vv, uu = np.meshgrid(v, u, indexing="ij")
        # camera frame: forward (1, 0, 0), left (0, 1, 0), up (0, 0, 1)
        local = np.stack([np.ones_like(uu), -uu, -vv], axis=-1).reshape(-1, 3)
        self._local = local / np.linalg.norm(local, axis=1, keepdims=True)
        self._pixel_area = (2.0 * tan_h / rc.width) * (2.0 * tan_v / rc.height)
        """Area of one pixel on the image plane at unit focal length."""
        self.scale = metres_per_unit(world.scenario)
        self.grid = LogOddsGrid(world.workspace, rc.logodds)
        self._tree = cKDTree(world.targets * self.scale) if world.n_targets else None
        self._n_targets = world.n_targets
        self._last: tuple[np.ndarray, ...] | None = None
        self.images = 0
        self.detections = 0
        self.false_detections = 0
        self.missed = 0
        """Apples visible with enough pixels but dropped by the miss model."""
        self.displacement_m_sum = 0.0
        """Sum over matched detections of the metres between where the robot placed the
        detection (believed frame) and the true apple it matched."""

    @property
    def last_frame(self) -> Frame | None:
        """The images and detections of the last shot (None before the first)."""
        if self._last is None:
            return None
        ranges, instance, dirs, px, false = self._last
        metres = np.linalg.norm(dirs.astype(np.float64) * self.scale, axis=1)
        range_m = np.where(np.isfinite(ranges), ranges * metres, np.nan)
        shape = (self.height, self.width)
        return Frame(range_m.reshape(shape).astype(np.float32), instance.reshape(shape), px, false)

    # -- geometry ------------------------------------------------------------------------
    def directions(self, yaw: float) -> np.ndarray:
        """Unit ray directions of every pixel (``H*W x 3`` float32, row-major) at ``yaw``."""
        out = np.empty(self._local.shape, dtype=np.float32)
        _rotate_yaw(self._local, math.cos(yaw), math.sin(yaw), out)
        return out

    def render(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Noise-free ranges (workspace units, inf: no return), instance ids and ray
        directions of every pixel from ``pose`` (flat, row-major)."""
        dirs = self.directions(pose.yaw)
        ranges, instance = self._scene.cast(pose.position, dirs, self.config.max_range, NO_RETURN)
        return ranges, instance, dirs

    def expected_pixels(self, centres: np.ndarray, pose: Pose) -> np.ndarray:
        """Pixels an unhidden apple at each of ``centres`` would cover, seen from ``pose``:
        its solid angle over a pixel's at its direction (``cos^3`` off the optical axis)."""
        rel = centres - pose.position
        dist = np.linalg.norm(rel, axis=1)
        r = self.mesh.apple_radius
        ratio = np.clip(r / np.maximum(dist, r), 0.0, 1.0)
        solid = 2.0 * math.pi * (1.0 - np.sqrt(1.0 - ratio**2))
        forward = np.array((math.cos(pose.yaw), math.sin(pose.yaw), 0.0))
        cos = np.clip(rel @ forward / np.maximum(dist, 1e-12), 1e-3, 1.0)
        return solid / (self._pixel_area * cos**3)

    # -- the sensor ----------------------------------------------------------------------
    def observe(self, pose: Pose, belief: np.ndarray) -> Reading:
        """One shot from ``pose`` (true and believed alike): fuse it into ``belief``."""
        return self.observe_from(pose, pose, belief)

    def observe_from(self, true_pose: Pose, believed: Pose, belief: np.ndarray) -> Reading:
        """Render from ``true_pose``; map and place the detections from ``believed``.

        Returns the believed pose, the true apples matched by a detection (``visible``,
        for the score), the detections in the believed frame and the count of false ones.
        """
        noise = self.config.noise
        rng = self.rng
        ranges, instance, dirs_true = self.render(true_pose)
        if noise.depth_sigma0_m > 0 or noise.depth_k_per_m > 0:
            assert rng is not None
            normals = rng.standard_normal(int(np.count_nonzero(np.isfinite(ranges))))
            _add_depth_noise(
                ranges, dirs_true, normals, self.scale, noise.depth_sigma0_m, noise.depth_k_per_m
            )
        same_yaw = believed.yaw == true_pose.yaw
        dirs_belief = dirs_true if same_yaw else self.directions(believed.yaw)
        self.grid.integrate(believed.position, dirs_belief, ranges, self.config.max_range, belief)
        true_pts, px = self._detect(instance, ranges, true_pose)
        if noise.false_per_image > 0:
            assert rng is not None
            k_false = int(rng.poisson(noise.false_per_image))
            returns = np.flatnonzero(np.isfinite(ranges)) if k_false else ranges[:0]
            if returns.size:
                pick = returns[rng.integers(0, returns.size, size=k_false)]
                picked = self._local[pick] * ranges[pick, None]  # camera frame
                true_pts = np.concatenate([true_pts, _to_world(picked, true_pose)])
                rc = np.stack([pick // self.width, pick % self.width], axis=1) + 0.5
                px = np.concatenate([px, rc])
        if noise.position_sigma_m > 0 and len(true_pts):
            assert rng is not None
            error = rng.normal(0.0, noise.position_sigma_m, size=true_pts.shape) / self.scale
        else:
            error = np.zeros_like(true_pts)
        # one camera-frame measurement, placed with the true pose (for the score) and
        # with the believed pose (for the robot's map)
        belief_pts = _to_world(_to_camera(true_pts, true_pose), believed) + error
        true_pts = true_pts + error
        visible, false, matched = self._match(true_pts)
        self.grid.mark_targets(belief_pts, belief)
        self.images += 1
        self.detections += len(true_pts)
        self.false_detections += int(false.sum())
        if matched.size:
            gap = (belief_pts[~false] - self.world.targets[matched]) * self.scale
            self.displacement_m_sum += float(np.linalg.norm(gap, axis=1).sum())
        self._last = (ranges, instance, dirs_true, px, false)
        return Reading(believed, visible, belief_pts, int(false.sum()))

    # -- internals -----------------------------------------------------------------------
    def _detect(
        self, instance: np.ndarray, ranges: np.ndarray, pose: Pose
    ) -> tuple[np.ndarray, np.ndarray]:
        """The apples detected in one image: their points in the world (seen from
        ``pose``, the centroid of their pixels' 3D points) and image positions."""
        noise = self.config.noise
        apple = instance >= 0
        none = np.zeros((0, 3)), np.zeros((0, 2))
        if not apple.any():
            return none
        ids = instance[apple]
        n = self._n_targets
        count = np.bincount(ids, minlength=n)
        seen = np.flatnonzero(count >= self.config.rendered.min_pixels)
        if not seen.size:
            return none
        pix = np.flatnonzero(apple)
        local_pts = self._local[pix] * ranges[pix, None]  # the apple pixels' points
        cnt = count[seen].astype(np.float64)

        def mean(values: np.ndarray) -> np.ndarray:
            return np.bincount(ids, weights=values, minlength=n)[seen] / cnt

        centroid = np.stack([mean(local_pts[:, a]) for a in range(3)], axis=1)
        px = np.stack([mean((pix // self.width) + 0.5), mean((pix % self.width) + 0.5)], axis=1)
        world_pts = _to_world(centroid, pose)
        if noise.miss_base > 0 or noise.miss_per_m > 0 or noise.miss_occluded > 0:
            assert self.rng is not None
            dist_m = np.linalg.norm((world_pts - pose.position) * self.scale, axis=1)
            expected = self.expected_pixels(self.world.targets[seen], pose)
            occluded = 1.0 - np.clip(cnt / np.maximum(expected, 1e-12), 0.0, 1.0)
            p_miss = np.clip(
                noise.miss_base + noise.miss_per_m * dist_m + noise.miss_occluded * occluded,
                0.0,
                1.0,
            )
            keep = self.rng.random(seen.size) >= p_miss
            self.missed += int((~keep).sum())
            world_pts, px = world_pts[keep], px[keep]
        return world_pts, px

    def _match(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The true apples matched by detections at ``points`` (true frame; each once),
        which detections matched none, and the apple each other one matched (the
        nearest within ``match_radius_m``)."""
        none = np.zeros(0, dtype=np.int64)
        if not len(points) or self._tree is None:
            return none, np.ones(len(points), dtype=np.bool_), none
        dist, idx = self._tree.query(
            points * self.scale, distance_upper_bound=self.config.rendered.match_radius_m
        )
        false = ~np.isfinite(dist)
        matched = idx[~false].astype(np.int64)
        return np.unique(matched), false, matched


@jit(nogil=True)
def _add_depth_noise(
    ranges: np.ndarray,
    dirs: np.ndarray,
    normals: np.ndarray,
    scale: np.ndarray,
    sigma0: float,
    k: float,
) -> None:
    """Perturb the finite ``ranges`` (workspace units along the unit ``dirs``; ``scale``:
    metres per unit along x, y, z) in order, the i-th by ``sigma0 + k d^2`` metres times
    ``normals[i]``; a range stays above :data:`_MIN_RANGE_FRACTION` of its true value."""
    i = 0
    for r in range(ranges.shape[0]):
        d = ranges[r]
        if not np.isfinite(d):
            continue
        m = math.sqrt(
            (dirs[r, 0] * scale[0]) ** 2
            + (dirs[r, 1] * scale[1]) ** 2
            + (dirs[r, 2] * scale[2]) ** 2
        )
        d_m = d * m
        noisy = (d_m + (sigma0 + k * d_m * d_m) * normals[i]) / m
        i += 1
        ranges[r] = max(noisy, _MIN_RANGE_FRACTION * d)


@jit(nogil=True)
def _rotate_yaw(local: np.ndarray, c: float, s: float, out: np.ndarray) -> None:
    """``out`` (float32) = the camera-frame unit vectors ``local`` turned by the yaw whose
    cosine and sine are ``c`` and ``s``."""
    for i in range(local.shape[0]):
        x = local[i, 0]
        y = local[i, 1]
        out[i, 0] = c * x - s * y
        out[i, 1] = s * x + c * y
        out[i, 2] = local[i, 2]


def _to_world(local: np.ndarray, pose: Pose) -> np.ndarray:
    """Camera-frame points (forward, left, up) to the world frame of ``pose``."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    out = np.empty_like(local, dtype=np.float64)
    out[:, 0] = pose.x + c * local[:, 0] - s * local[:, 1]
    out[:, 1] = pose.y + s * local[:, 0] + c * local[:, 1]
    out[:, 2] = pose.z + local[:, 2]
    return out


def _to_camera(points: np.ndarray, pose: Pose) -> np.ndarray:
    """World points to the camera frame of ``pose`` (the inverse of :func:`_to_world`)."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    rel = np.asarray(points, dtype=np.float64) - pose.position
    out = np.empty_like(rel)
    out[:, 0] = c * rel[:, 0] + s * rel[:, 1]
    out[:, 1] = -s * rel[:, 0] + c * rel[:, 1]
    out[:, 2] = rel[:, 2]
    return out
