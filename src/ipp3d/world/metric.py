"""Metres per workspace unit of a scenario, for the models whose parameters are physical.

A scenario with a metric workspace (``extent`` and ``voxel_size``,
:class:`~ipp3d.world.workspace.Workspace`) is already in metres: one unit is one metre.
A unit-cube scenario with a ``metric_scale`` says how many metres one unit spans along
x, y and z. The noise models of the rendered
camera and the localisation drift are stated in metres, so they need that scale; a
unit-cube scenario without one is taken to span :data:`DEFAULT_METRES_PER_UNIT` metres
along every axis.
"""

from __future__ import annotations

import numpy as np

from ipp3d.world.scenario import Scenario

DEFAULT_METRES_PER_UNIT = 50.0
"""Metres spanned by one workspace unit when a scenario states no ``metric_scale``: a
50 m orchard block, so that the default 50-voxel grid has 1 m voxels and the default
camera range (0.24 units) is 12 m."""


def metres_per_unit(scenario: Scenario) -> np.ndarray:
    """Metres per workspace unit along x, y and z (float64, shape ``(3,)``)."""
    if scenario.metric_scale is not None:
        return np.asarray(scenario.metric_scale, dtype=np.float64).reshape(3)
    if scenario.is_metric:
        return np.ones(3)
    return np.full(3, DEFAULT_METRES_PER_UNIT)


def metric_length(vectors: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Lengths in metres of displacement vectors (``... x 3``, workspace units)."""
    v = np.asarray(vectors, dtype=np.float64)
    return np.linalg.norm(v * scale, axis=-1)
