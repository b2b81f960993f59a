"""Straight-line reachability through known-free space with a safety margin."""

from __future__ import annotations

import numba
import numpy as np

from ipp3d.world.traversal import segment_clear_with_margin


@numba.njit(cache=True, nogil=True)
def reachable_batch(
    labels: np.ndarray,
    origin: np.ndarray,
    targets: np.ndarray,
    free: int,
    unknown: int,
    margin: int,
    buf: np.ndarray,
    out: np.ndarray,
) -> None:
    """``out[i]`` = whether the segment ``origin -> targets[i]`` is clear (see traversal)."""
    for i in range(targets.shape[0]):
        out[i] = segment_clear_with_margin(labels, origin, targets[i], free, unknown, margin, buf)
