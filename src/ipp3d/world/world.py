"""The true world: a voxel grid rasterised from a :class:`Scenario`.

Only the sensor and the evaluation metrics read this; planners see the belief map.
Trees and obstacles are boxes (see :func:`~ipp3d.world.voxels.box_slices`); crowns are
ellipsoids covering the voxels whose centres lie inside them (:func:`crown_region`).
"""

from __future__ import annotations

import numpy as np

from ipp3d.errors import ScenarioError
from ipp3d.world.scenario import Crown, Scenario, Tree
from ipp3d.world.voxels import FREE, OCCUPIED, TARGET, box_slices, voxel_index

Region = tuple[tuple[slice, slice, slice], np.ndarray]
"""A sub-block of the grid (index slices) and a boolean mask of the same shape."""

FACE_OFFSETS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)
"""The six face neighbours of a voxel."""


class World:
    """Ground-truth occupancy (``labels``) and target lookup (``target_index``).

    Attributes:
        scenario: the description this grid was built from.
        resolution: voxels per axis ``R``.
        labels: ``R x R x R`` uint8 of FREE / OCCUPIED / TARGET.
        target_index: ``R x R x R`` int32, the target id in each TARGET voxel, else -1.
        targets: ``N x 3`` target positions; ``target_voxels``: their voxel indices.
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
        self.target_voxels = voxel_index(self.targets, res)
        target_index = np.full((res, res, res), -1, dtype=np.int32)
        for i, (a, b, c) in enumerate(self.target_voxels):
            if target_index[a, b, c] >= 0:
                raise ScenarioError(
                    f"targets[{target_index[a, b, c]}] and targets[{i}] fall in the same voxel "
                    f"({a}, {b}, {c}); at most one target per voxel"
                )
            target_index[a, b, c] = i
            labels[a, b, c] = TARGET
        self.labels = labels
        self.target_index = target_index
        start_voxel = tuple(voxel_index(scenario.start.position, res))
        if labels[start_voxel] != FREE:
            raise ScenarioError(
                f"start pose {list(scenario.start)[:3]} lies inside an obstacle, tree or target"
            )

    @property
    def n_targets(self) -> int:
        """Number of targets in the world."""
        return len(self.targets)

    def occupied_mask(self) -> np.ndarray:
        """Boolean grid of voxels that block flight (trees, obstacles, targets)."""
        return self.labels != FREE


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


def solid_region(solid: Tree | Crown, resolution: int) -> Region:
    """The voxels of a tree box or a crown as a block and a mask (see :func:`crown_region`)."""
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
