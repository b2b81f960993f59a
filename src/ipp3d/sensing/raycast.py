"""Numba kernel that casts a bundle of camera rays through the true voxel grid.

Each ray walks the grid voxel by voxel (Amanatides & Woo) from the camera centre up to
the maximum range. Every voxel it passes is copied from the true grid into the belief
grid; with occlusion the ray stops at the first non-free voxel (tree, obstacle or
target), without occlusion it carries on to full range. Targets hit are reported once
per call.
"""

from __future__ import annotations

import numba
import numpy as np

_INF = 1e30


@numba.njit(cache=True, nogil=True)
def cast_rays(
    labels: np.ndarray,
    target_index: np.ndarray,
    belief: np.ndarray,
    origin: np.ndarray,
    dirs: np.ndarray,
    max_range: float,
    occlusion: bool,
    free: int,
    stamp: np.ndarray,
    stamp_value: int,
    hits_out: np.ndarray,
) -> int:
    """Cast ``dirs`` (``M x 3`` unit vectors) from ``origin``; return the number of targets seen.

    ``belief`` is updated in place. Seen target ids are written to ``hits_out``; ``stamp``
    (one int64 per target) deduplicates them within this call using ``stamp_value``.
    """
    res = labels.shape[0]
    ox = origin[0] * res
    oy = origin[1] * res
    oz = origin[2] * res
    t_end = max_range * res
    i0 = min(max(int(np.floor(ox)), 0), res - 1)
    j0 = min(max(int(np.floor(oy)), 0), res - 1)
    k0 = min(max(int(np.floor(oz)), 0), res - 1)
    n_hits = 0
    for r in range(dirs.shape[0]):
        dx = dirs[r, 0]
        dy = dirs[r, 1]
        dz = dirs[r, 2]
        ix, iy, iz = i0, j0, k0
        sx = 1 if dx > 0 else (-1 if dx < 0 else 0)
        sy = 1 if dy > 0 else (-1 if dy < 0 else 0)
        sz = 1 if dz > 0 else (-1 if dz < 0 else 0)
        tdx = abs(1.0 / dx) if dx != 0 else _INF
        tdy = abs(1.0 / dy) if dy != 0 else _INF
        tdz = abs(1.0 / dz) if dz != 0 else _INF
        tmx = ((ix + 1 - ox) if sx > 0 else (ox - ix)) * tdx if sx != 0 else _INF
        tmy = ((iy + 1 - oy) if sy > 0 else (oy - iy)) * tdy if sy != 0 else _INF
        tmz = ((iz + 1 - oz) if sz > 0 else (oz - iz)) * tdz if sz != 0 else _INF
        while True:
            lab = labels[ix, iy, iz]
            belief[ix, iy, iz] = lab
            if lab != free:
                tid = target_index[ix, iy, iz]
                if tid >= 0 and stamp[tid] != stamp_value:
                    stamp[tid] = stamp_value
                    hits_out[n_hits] = tid
                    n_hits += 1
                if occlusion:
                    break
            if tmx <= tmy and tmx <= tmz:
                if tmx > t_end:
                    break
                ix += sx
                tmx += tdx
                if ix < 0 or ix >= res:
                    break
            elif tmy <= tmz:
                if tmy > t_end:
                    break
                iy += sy
                tmy += tdy
                if iy < 0 or iy >= res:
                    break
            else:
                if tmz > t_end:
                    break
                iz += sz
                tmz += tdz
                if iz < 0 or iz >= res:
                    break
    return n_hits
