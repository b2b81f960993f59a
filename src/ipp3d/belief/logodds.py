"""Occupancy from depth images: a log-odds voxel grid with OctoMap's update rule.

Each depth pixel is a ray from the camera to the surface it hit. Every voxel the ray
crosses before its end point is evidence of free space (a *miss*), the voxel holding the
end point is evidence of a surface (a *hit*); a pixel without a return within range
clears the whole range. Per voxel the log-odds ``L = log(p / (1 - p))`` of being occupied
moves by ``logit(hit_prob)`` or ``logit(miss_prob)`` and is clamped to
``[logit(clamp_min), logit(clamp_max)]`` so that the map stays able to change. As in
OctoMap, one scan changes a voxel once: a voxel hit by any pixel of the scan counts as a
hit, even when other pixels pass through it. Also as OctoMap's ``discretize`` option of
``insertPointCloud``, pixels whose end points (the return, or the point at full range)
fall in the same voxel are traced once: near the camera a voxel is wider than a pixel,
so most of an image's rays would walk the same voxels again. This holds for end points
beyond the grid's edge too (kept in a small hash table per scan), where a camera near the
edge sends most of its rays.

The robot's uint8 belief grid (:class:`~ipp3d.belief.occupancy.BeliefMap`) gets the
thresholded state of every voxel a scan touched: FREE below ``occupied_prob``, OCCUPIED
at or above it (TARGET where a detection of a target lies in an occupied voxel); voxels
never touched stay UNKNOWN.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ipp3d._jit_cache import jit
from ipp3d.config import Config, require
from ipp3d.world.traversal import axis_walk
from ipp3d.world.voxels import FREE, OCCUPIED, TARGET
from ipp3d.world.workspace import Grid, as_workspace


def logit(p: float) -> float:
    """``log(p / (1 - p))``."""
    return math.log(p / (1.0 - p))


@dataclasses.dataclass(frozen=True)
class LogOddsConfig(Config):
    """Sensor model of the log-odds update (probabilities; OctoMap's defaults)."""

    hit_prob: float = 0.7
    """Probability that a voxel holding a depth return is occupied (> 0.5)."""
    miss_prob: float = 0.4
    """Probability that a voxel a ray passes through is occupied (< 0.5)."""
    clamp_min: float = 0.1192
    """Lowest occupancy probability a voxel can reach (its log-odds is clamped there)."""
    clamp_max: float = 0.971
    """Highest occupancy probability a voxel can reach."""
    occupied_prob: float = 0.5
    """A voxel whose probability is at least this is OCCUPIED in the belief, else FREE."""

    def __post_init__(self) -> None:
        require(0.5 < self.hit_prob < 1, "hit_prob must be in (0.5, 1)")
        require(0 < self.miss_prob < 0.5, "miss_prob must be in (0, 0.5)")
        require(0 < self.clamp_min < 0.5, "clamp_min must be in (0, 0.5)")
        require(0.5 < self.clamp_max < 1, "clamp_max must be in (0.5, 1)")
        require(
            self.clamp_min < self.occupied_prob < self.clamp_max,
            "occupied_prob must lie between clamp_min and clamp_max",
        )


_KEY_OFFSET = 1 << 20
"""Added to each voxel index of an end point outside the grid to make it non-negative."""
_KEY_SPAN = 1 << 21
"""Values per axis of an outside end point's key (indices within +-2^20 voxels)."""
_HASH_MULTIPLIER = np.uint64(0x9E3779B97F4A7C15)
"""Fibonacci hashing's multiplier (2^64 over the golden ratio)."""


@jit(nogil=True)
def _fuse_scan(
    logodds: np.ndarray,
    stamp: np.ndarray,
    end_stamp: np.ndarray,
    scan: int,
    scale: float,
    origin: np.ndarray,
    dirs: np.ndarray,
    ranges: np.ndarray,
    max_range: float,
    l_hit: float,
    l_miss: float,
    l_min: float,
    l_max: float,
    l_occ: float,
    targets: np.ndarray,
    belief: np.ndarray,
    observed: np.ndarray,
    touched: np.ndarray,
    outside_keys: np.ndarray,
    outside_stamp: np.ndarray,
) -> int:
    """One scan's update (see the module docstring); returns the number of voxels changed.

    ``ranges`` are distances along the unit ``dirs`` in workspace lengths (> ``max_range``
    or inf: no return); ``scale`` is the grid's voxels per unit length. The changed
    voxels are set in ``observed`` and their flat indices written to ``touched``.
    ``stamp`` marks the voxels of this scan: ``2 * scan`` free, ``2 * scan + 1`` hit.
    ``outside_keys`` and ``outside_stamp`` are an open-addressing hash table (a power of
    two slots, more than rays) of the end voxels beyond the grid's edge; a slot not
    stamped with ``scan`` is empty.
    """
    free_mark = 2 * scan
    hit_mark = free_mark + 1
    nx, ny, nz = logodds.shape
    ox = origin[0] * scale
    oy = origin[1] * scale
    oz = origin[2] * scale
    i0 = min(max(int(np.floor(ox)), 0), nx - 1)
    j0 = min(max(int(np.floor(oy)), 0), ny - 1)
    k0 = min(max(int(np.floor(oz)), 0), nz - 1)
    n = 0
    m = dirs.shape[0]
    walk = np.zeros(m, dtype=np.bool_)
    mask = outside_keys.shape[0] - 1
    last_key = -1
    # pass 1: the end points (hits), and the first ray of each end voxel
    for r in range(m):
        d = ranges[r]
        hit = d <= max_range
        t = d if hit else max_range
        hx = int(np.floor(ox + dirs[r, 0] * t * scale))
        hy = int(np.floor(oy + dirs[r, 1] * t * scale))
        hz = int(np.floor(oz + dirs[r, 2] * t * scale))
        if not (0 <= hx < nx and 0 <= hy < ny and 0 <= hz < nz):
            # beyond the edge: the first ray of each end voxel, found in a hash table
            # (the previous ray's voxel checked first: neighbouring pixels share it)
            key = ((hx + _KEY_OFFSET) * _KEY_SPAN + (hy + _KEY_OFFSET)) * _KEY_SPAN + (
                hz + _KEY_OFFSET
            )
            if key == last_key:
                continue
            last_key = key
            slot = int((np.uint64(key) * _HASH_MULTIPLIER) >> np.uint64(32)) & mask
            while True:
                if outside_stamp[slot] != scan:
                    outside_stamp[slot] = scan
                    outside_keys[slot] = key
                    walk[r] = True
                    break
                if outside_keys[slot] == key:
                    break
                slot = (slot + 1) & mask
        elif hit:
            if stamp[hx, hy, hz] != hit_mark:
                stamp[hx, hy, hz] = hit_mark
                touched[n] = (hx * ny + hy) * nz + hz
                n += 1
                walk[r] = True
        elif end_stamp[hx, hy, hz] != scan:
            end_stamp[hx, hy, hz] = scan
            walk[r] = True
    # pass 2: the free space in front of them
    for r in range(m):
        if not walk[r]:
            continue
        d = ranges[r]
        hit = d <= max_range
        t_end = (d if hit else max_range) * scale
        ex = int(np.floor(ox + dirs[r, 0] * d * scale)) if hit else -1
        ey = int(np.floor(oy + dirs[r, 1] * d * scale)) if hit else -1
        ez = int(np.floor(oz + dirs[r, 2] * d * scale)) if hit else -1
        ix, iy, iz = i0, j0, k0
        sx, tdx, tmx = axis_walk(ox, ix, dirs[r, 0])
        sy, tdy, tmy = axis_walk(oy, iy, dirs[r, 1])
        sz, tdz, tmz = axis_walk(oz, iz, dirs[r, 2])
        while True:
            if ix == ex and iy == ey and iz == ez:
                break
            if stamp[ix, iy, iz] < free_mark:
                stamp[ix, iy, iz] = free_mark
                touched[n] = (ix * ny + iy) * nz + iz
                n += 1
            if tmx <= tmy and tmx <= tmz:
                if tmx >= t_end:
                    break
                ix += sx
                tmx += tdx
                if ix < 0 or ix >= nx:
                    break
            elif tmy <= tmz:
                if tmy >= t_end:
                    break
                iy += sy
                tmy += tdy
                if iy < 0 or iy >= ny:
                    break
            else:
                if tmz >= t_end:
                    break
                iz += sz
                tmz += tdz
                if iz < 0 or iz >= nz:
                    break
    # apply: once per voxel, then write the thresholded state into the belief
    for q in range(n):
        key = touched[q]
        i = key // (ny * nz)
        j = (key // nz) % ny
        k = key % nz
        if stamp[i, j, k] == hit_mark:
            v = min(logodds[i, j, k] + l_hit, l_max)
        else:
            v = max(logodds[i, j, k] + l_miss, l_min)
        logodds[i, j, k] = v
        observed[i, j, k] = True
        if v >= l_occ:
            belief[i, j, k] = TARGET if targets[i, j, k] else OCCUPIED
        else:
            belief[i, j, k] = FREE
    return n


@jit(nogil=True)
def _mark_targets(
    points: np.ndarray,
    scale: float,
    upper: np.ndarray,
    l_occ: float,
    logodds: np.ndarray,
    targets: np.ndarray,
    belief: np.ndarray,
) -> None:
    """Set ``targets`` at the voxel of every point inside ``[0, upper]``; those whose
    log-odds is at least ``l_occ`` become TARGET in ``belief``."""
    nx, ny, nz = logodds.shape
    for q in range(points.shape[0]):
        x, y, z = points[q, 0], points[q, 1], points[q, 2]
        if not (0.0 <= x <= upper[0] and 0.0 <= y <= upper[1] and 0.0 <= z <= upper[2]):
            continue
        i = min(max(int(np.floor(x * scale)), 0), nx - 1)
        j = min(max(int(np.floor(y * scale)), 0), ny - 1)
        k = min(max(int(np.floor(z * scale)), 0), nz - 1)
        targets[i, j, k] = True
        if logodds[i, j, k] >= l_occ:
            belief[i, j, k] = TARGET


class LogOddsGrid:
    """The log-odds occupancy grid a depth camera builds (one per mission)."""

    def __init__(self, grid: Grid, config: LogOddsConfig | None = None) -> None:
        self.config = cfg = config or LogOddsConfig()
        self.workspace = ws = as_workspace(grid)
        shape = ws.shape
        self.logodds = np.zeros(shape, dtype=np.float32)
        """Log-odds of every voxel; 0 (probability 0.5) until a scan touches it."""
        self.observed = np.zeros(shape, dtype=np.bool_)
        """Voxels touched by at least one scan."""
        self.targets = np.zeros(shape, dtype=np.bool_)
        """Voxels holding at least one target detection."""
        self._stamp = np.zeros(shape, dtype=np.int32)
        self._end_stamp = np.zeros(shape, dtype=np.int32)
        self._touched = np.empty(0, dtype=np.int64)
        """Changed voxels of one scan; grown to :meth:`_capacity` when a scan needs it."""
        self._outside_keys = np.zeros(0, dtype=np.int64)
        self._outside_stamp = np.zeros(0, dtype=np.int32)
        """Hash table of one scan's end voxels outside the grid (more slots than rays)."""
        self._scans = 0
        self._l = (
            logit(cfg.hit_prob),
            logit(cfg.miss_prob),
            logit(cfg.clamp_min),
            logit(cfg.clamp_max),
            logit(cfg.occupied_prob),
        )

    def integrate(
        self,
        origin: np.ndarray,
        dirs: np.ndarray,
        ranges: np.ndarray,
        max_range: float,
        belief: np.ndarray,
    ) -> int:
        """Fuse one depth scan taken at ``origin`` (workspace coordinates) into the grid.

        ``dirs`` (``M x 3`` unit vectors) and ``ranges`` (``M``, workspace lengths; inf or
        beyond ``max_range`` for no return) are the pixels' rays. ``belief`` (the robot's
        uint8 grid) gets the new state of every voxel changed. Returns how many changed.
        """
        self._scans += 1
        need = self._capacity(len(dirs), max_range)
        if self._touched.size < need:
            self._touched = np.empty(need, dtype=np.int64)
        if self._outside_keys.size <= len(dirs):
            slots = 1 << max(4, (2 * len(dirs) - 1).bit_length())
            self._outside_keys = np.zeros(slots, dtype=np.int64)
            self._outside_stamp = np.zeros(slots, dtype=np.int32)
        l_hit, l_miss, l_min, l_max, l_occ = self._l
        n = _fuse_scan(
            self.logodds,
            self._stamp,
            self._end_stamp,
            self._scans,
            self.workspace.scale,
            np.ascontiguousarray(origin, dtype=np.float64),
            np.ascontiguousarray(dirs),  # float32 or float64, widened exactly
            np.ascontiguousarray(ranges, dtype=np.float64),
            float(max_range),
            l_hit,
            l_miss,
            l_min,
            l_max,
            l_occ,
            self.targets,
            belief,
            self.observed,
            self._touched,
            self._outside_keys,
            self._outside_stamp,
        )
        return int(n)

    def _capacity(self, rays: int, max_range: float) -> int:
        """Most voxels one scan of ``rays`` rays can change: each ray crosses at most
        three voxels per voxel length of its range, plus the two at its ends; never more
        than the grid holds."""
        per_ray = 3 * (math.ceil(max_range * self.workspace.scale) + 2)
        return min(self.workspace.n_voxels, rays * per_ray)

    def mark_targets(self, points: np.ndarray, belief: np.ndarray) -> None:
        """Record target detections at ``points`` (``K x 3``); occupied ones become TARGET."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        _mark_targets(
            pts,
            self.workspace.scale,
            np.asarray(self.workspace.upper, dtype=np.float64),
            self._l[4],
            self.logodds,
            self.targets,
            belief,
        )

    def probability(self) -> np.ndarray:
        """Occupancy probability of every voxel (0.5 where never observed)."""
        return 1.0 / (1.0 + np.exp(-self.logodds.astype(np.float64)))

    def occupied_mask(self) -> np.ndarray:
        """Voxels observed and at or above ``occupied_prob``."""
        return self.observed & (self.logodds >= self._l[4])
