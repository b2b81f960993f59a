"""The true world: a voxel grid rasterised from a :class:`Scenario`.

Only the sensor and the evaluation metrics read this; planners see the belief map.
Trees and obstacles are boxes (see :func:`~ipp3d.world.voxels.box_slices`); crowns are
ellipsoids covering the voxels whose centres lie inside them (:func:`crown_region`).
"""

from __future__ import annotations

import numpy as np

from ipp3d.errors import ScenarioError
from ipp3d.world.scenario import Crown, Obstacle, Scenario, Tree
from ipp3d.world.voxels import FREE, OCCUPIED, TARGET, box_slices, voxel_index

Region = tuple[tuple[slice, slice, slice], np.ndarray]
"""A sub-block of the grid (index slices) and a boolean mask of the same shape."""

FACE_OFFSETS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)
"""The six face neighbours of a voxel."""

_NO_OWNER = -1
"""Owner code of a target voxel outside every solid."""


class World:
    """Ground-truth occupancy (``labels``) and the target lookup of each TARGET voxel.

    Several targets may share a voxel (fruit hang closer together than a voxel is wide);
    the voxel is then one TARGET voxel and seeing it sees all of its targets. The lookup
    is a compressed table over the distinct target voxels, sorted by flat voxel index
    ``(i * R + j) * R + k``: slot ``s`` holds voxel ``slot_keys[s]`` and the targets
    ``slot_targets[slot_start[s]:slot_start[s + 1]]`` (ascending ids). It costs memory
    per target, not per voxel, and a ray finds a voxel's slot by binary search.

    Attributes:
        scenario: the description this grid was built from.
        resolution: voxels per axis ``R``.
        labels: ``R x R x R`` uint8 of FREE / OCCUPIED / TARGET.
        targets: ``N x 3`` target positions; ``target_voxels``: their voxel indices.
        slot_keys: sorted int64 flat indices of the distinct target voxels.
        slot_start: int64 offsets (``len(slot_keys) + 1``) into ``slot_targets``.
        slot_targets: int64 target ids grouped by voxel.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        res = self.resolution = scenario.resolution
        labels = np.full((res, res, res), FREE, dtype=np.uint8)
        for tree in scenario.trees:
            labels[box_slices(*tree.box, res)] = OCCUPIED
        for obstacle in scenario.obstacles:
            labels[box_slices(*obstacle.box, res)] = OCCUPIED
        for crown in scenario.crowns:
            region, mask = crown_region(crown, res)
            labels[region][mask] = OCCUPIED
        self.targets = scenario.targets
        voxels = self.target_voxels = voxel_index(self.targets, res)
        a, b, c = voxels[:, 0], voxels[:, 1], voxels[:, 2]
        buried = np.flatnonzero(labels[a, b, c] != FREE)
        if buried.size:
            found = buried_target(scenario) or (int(buried[0]), "a tree or obstacle")
            raise ScenarioError(buried_message(scenario, *found))
        labels[a, b, c] = TARGET
        flat = flat_voxel_index(voxels, res)
        order = np.argsort(flat, kind="stable")
        keys, first = np.unique(flat[order], return_index=True)
        self.slot_keys = keys.astype(np.int64)
        self.slot_start = np.append(first, len(order)).astype(np.int64)
        self.slot_targets = order.astype(np.int64)
        self.labels = labels
        start_voxel = tuple(voxel_index(scenario.start.position, res))
        if labels[start_voxel] != FREE:
            raise ScenarioError(
                f"start pose {list(scenario.start)[:3]} lies inside an obstacle, tree or target"
            )

    @property
    def n_targets(self) -> int:
        """Number of targets in the world (every target counts, shared voxels too)."""
        return len(self.targets)

    def targets_at(self, voxel: tuple[int, int, int] | np.ndarray) -> np.ndarray:
        """Ids of the targets in ``voxel`` (ascending int64; empty for a non-target voxel)."""
        key = int(flat_voxel_index(np.asarray(voxel, dtype=np.int64), self.resolution))
        s = int(np.searchsorted(self.slot_keys, key))
        if s == len(self.slot_keys) or self.slot_keys[s] != key:
            return np.zeros(0, dtype=np.int64)
        return self.slot_targets[self.slot_start[s] : self.slot_start[s + 1]].copy()

    def occupied_mask(self) -> np.ndarray:
        """Boolean grid of voxels that block flight (trees, obstacles, targets)."""
        return self.labels != FREE


def flat_voxel_index(voxels: np.ndarray, resolution: int) -> np.ndarray:
    """Row-major flat index ``(i * R + j) * R + k`` of voxel indices (``... x 3``)."""
    v = np.asarray(voxels, dtype=np.int64)
    return (v[..., 0] * resolution + v[..., 1]) * resolution + v[..., 2]


def buried_target(scenario: Scenario) -> tuple[int, str] | None:
    """The first target whose voxel lies in a tree, obstacle or crown, and that solid.

    Returns ``(target index, "trees[j]" | "obstacles[j]" | "crowns[j]")`` or ``None``. Such
    a target could never be seen (rays stop at the solid's surface), so scenarios holding
    one are refused. Uses the same rasterisation as :class:`World`, solid by solid over
    the target voxels only (no full grid).
    """
    if len(scenario.targets) == 0:
        return None
    res = scenario.resolution
    voxels = voxel_index(scenario.targets, res)
    owner = np.full(len(voxels), _NO_OWNER, dtype=np.int64)
    names: list[str] = []
    solids: list[tuple[str, tuple[Tree | Obstacle | Crown, ...]]] = [
        ("trees", scenario.trees),
        ("obstacles", scenario.obstacles),
        ("crowns", scenario.crowns),
    ]
    for field_name, group in solids:
        for j, solid in enumerate(group):
            inside = _region_contains(solid_region(solid, res), voxels)
            owner[inside & (owner == _NO_OWNER)] = len(names)
            names.append(f"{field_name}[{j}]")
    hit = np.flatnonzero(owner != _NO_OWNER)
    if not hit.size:
        return None
    return int(hit[0]), names[int(owner[hit[0]])]


def _region_contains(region: Region, voxels: np.ndarray) -> np.ndarray:
    """Which of the voxel indices (``n x 3``) a region's mask covers."""
    slices, mask = region
    lo = np.array([s.start for s in slices], dtype=np.int64)
    local = voxels - lo
    inside = np.all((local >= 0) & (local < np.array(mask.shape)), axis=1)
    out = np.zeros(len(voxels), dtype=np.bool_)
    rows = local[inside]
    out[inside] = mask[rows[:, 0], rows[:, 1], rows[:, 2]]
    return out


def buried_message(scenario: Scenario, i: int, solid: str) -> str:
    """The one-line error for target ``i`` inside ``solid`` (see :func:`buried_target`)."""
    p = [float(v) for v in scenario.targets[i]]
    return f"targets[{i}] {p} lies inside {solid}, where no camera can see it"


def crown_region(crown: Crown, resolution: int) -> Region:
    """The voxels of an ellipsoidal crown: its bounding block and the inside mask.

    A voxel belongs to the crown when its centre ``q`` satisfies
    ``sum(((q - center) / radii) ** 2) <= 1``; a crown smaller than a voxel still
    covers the voxel holding its centre.
    """
    centre = np.asarray(crown.center, dtype=np.float64)
    radii = np.asarray(crown.radii, dtype=np.float64)
    lo = np.clip(np.ceil((centre - radii) * resolution - 0.5), 0, resolution - 1).astype(int)
    hi = np.clip(np.floor((centre + radii) * resolution - 0.5), 0, resolution - 1).astype(int)
    hi = np.maximum(hi, lo)
    axes = [(np.arange(a, b + 1) + 0.5) / resolution for a, b in zip(lo, hi, strict=True)]
    qx, qy, qz = np.meshgrid(*axes, indexing="ij")
    inside = (
        ((qx - centre[0]) / radii[0]) ** 2
        + ((qy - centre[1]) / radii[1]) ** 2
        + ((qz - centre[2]) / radii[2]) ** 2
    ) <= 1.0
    region = (slice(lo[0], hi[0] + 1), slice(lo[1], hi[1] + 1), slice(lo[2], hi[2] + 1))
    if not inside.any():
        own = np.clip(np.floor(centre * resolution).astype(int), lo, hi) - lo
        inside[tuple(own)] = True
    return region, inside


def solid_region(solid: Tree | Obstacle | Crown, resolution: int) -> Region:
    """The voxels of a tree, obstacle or crown as a block and a mask (see :func:`crown_region`)."""
    if isinstance(solid, Crown):
        return crown_region(solid, resolution)
    region = box_slices(*solid.box, resolution)
    shape = tuple(s.stop - s.start for s in region)
    return region, np.ones(shape, dtype=np.bool_)


def surface_slots(region: Region, blocked: np.ndarray) -> np.ndarray:
    """Voxels face-adjacent to a solid that are not ``blocked``, as an ``n x 3`` index array.

    ``blocked`` is the ``R x R x R`` mask of voxels that cannot hold a target (all occupied
    space); the slots are where a target hangs on the outside of the solid, visible from
    the free space next to it. Sorted by index, without duplicates.
    """
    slices, mask = region
    offset = np.array([s.start for s in slices], dtype=np.int64)
    voxels = np.argwhere(mask) + offset
    res = blocked.shape[0]
    neighbours = (voxels[:, None, :] + FACE_OFFSETS[None, :, :]).reshape(-1, 3)
    inside = np.all((neighbours >= 0) & (neighbours < res), axis=1)
    neighbours = np.unique(neighbours[inside], axis=0)
    free = ~blocked[neighbours[:, 0], neighbours[:, 1], neighbours[:, 2]]
    return neighbours[free]
