"""Voxel labels shared by the true world and the belief map, and grid helpers.

The workspace is the unit cube split into ``resolution`` voxels per axis. Voxel ``i``
covers ``[i/res, (i+1)/res)`` on its axis. Boxes are rasterised by snapping each face
to the nearest grid plane, so a box covers the voxels whose centres lie inside it.
"""

from __future__ import annotations

import numpy as np

UNKNOWN: int = 0
"""Belief only: the voxel has never been observed."""
FREE: int = 1
"""Observed (or true) free space."""
OCCUPIED: int = 2
"""Tree, trunk, crown or obstacle: blocks rays and flight."""
TARGET: int = 3
"""A target (fruit): blocks rays like foliage and can be discovered."""

_SNAP_EPS = 1e-9


def snap_index(coord: np.ndarray | float, resolution: int) -> np.ndarray:
    """Grid-plane index nearest to ``coord`` (half-up rounding, tolerant of float noise)."""
    return np.floor(np.asarray(coord, dtype=np.float64) * resolution + 0.5 + _SNAP_EPS).astype(
        np.int64
    )


def voxel_index(points: np.ndarray, resolution: int) -> np.ndarray:
    """Index of the voxel containing each point (``... x 3``), clipped into the grid."""
    idx = np.floor(np.asarray(points, dtype=np.float64) * resolution).astype(np.int64)
    return np.clip(idx, 0, resolution - 1)


def voxel_centre(index: np.ndarray, resolution: int) -> np.ndarray:
    """Centre coordinates of voxel indices (``... x 3``)."""
    return (np.asarray(index, dtype=np.float64) + 0.5) / resolution


def box_slices(lo: np.ndarray, hi: np.ndarray, resolution: int) -> tuple[slice, slice, slice]:
    """Index slices of the voxels covered by the box ``[lo, hi]`` (at least one per axis)."""
    a = np.clip(snap_index(lo, resolution), 0, resolution - 1)
    b = np.clip(snap_index(hi, resolution), 0, resolution)
    b = np.maximum(b, a + 1)
    return (slice(int(a[0]), int(b[0])), slice(int(a[1]), int(b[1])), slice(int(a[2]), int(b[2])))
