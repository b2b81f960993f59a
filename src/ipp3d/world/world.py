"""The true world: a voxel grid rasterised from a :class:`Scenario`.

Only the sensor and the evaluation metrics read this; planners see the belief map.
"""

from __future__ import annotations

import numpy as np

from ipp3d.errors import ScenarioError
from ipp3d.world.scenario import Scenario
from ipp3d.world.voxels import FREE, OCCUPIED, TARGET, box_slices, voxel_index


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
