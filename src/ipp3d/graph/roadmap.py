"""Routing between points through clear straight segments.

Given points and which pairs are joined by a clear segment (see
:func:`~ipp3d.graph.reachability.clear_pairs`), a :class:`Roadmap` flies clear pairs
straight and routes every other pair along the shortest path over a sparse roadmap:
each point joined to its nearest clear neighbours within a radius. A route is then
shortened by string pulling (skipping every waypoint whose bypass is clear).
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import shortest_path

_MIN_EDGE = 1e-12
"""Roadmap edges are at least this long (a zero weight would mean "no edge" to scipy)."""
_NO_PATH = -9999
"""scipy's predecessor marker for 'no path'."""


class Roadmap:
    """Shortest clear routes between all pairs of ``n x 3`` ``points``.

    ``clear[i, j]``: the straight segment ``i -> j`` is clear (symmetric). The roadmap
    joins each point to its ``neighbours`` nearest clear points within ``edge_radius``,
    and point 0 (the start) to every point it sees.
    """

    def __init__(
        self, points: np.ndarray, clear: np.ndarray, edge_radius: float, neighbours: int
    ) -> None:
        euclid = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
        candidate = np.where(clear & (euclid <= edge_radius), euclid, np.inf)
        np.fill_diagonal(candidate, np.inf)
        k = min(neighbours, points.shape[0] - 1)
        edges = np.zeros_like(clear)
        if k > 0:
            nearest = np.argpartition(candidate, k - 1, axis=1)[:, :k]
            rows = np.repeat(np.arange(points.shape[0]), k)
            edges[rows, nearest.ravel()] = True
        edges &= np.isfinite(candidate)
        edges |= edges.T
        edges[0, :] = clear[0, :]
        edges[:, 0] = clear[:, 0]
        np.fill_diagonal(edges, False)
        graph = sparse.csr_matrix(np.where(edges, np.maximum(euclid, _MIN_EDGE), 0.0))
        dist, self._pred = shortest_path(
            graph, method="D", directed=False, return_predecessors=True
        )
        self.clear = clear
        self.dist: np.ndarray = np.where(clear, euclid, dist)
        """Travel distance between every pair (``inf`` when no route exists)."""

    def route(self, a: int, b: int) -> list[int]:
        """The points after ``a`` up to ``b`` to fly through (empty when unreachable)."""
        if self.clear[a, b]:
            return [b]
        path = [b]
        while path[-1] != a:
            p = int(self._pred[a, path[-1]])
            if p == _NO_PATH or p < 0:
                return []
            path.append(p)
        return self._shortcut(path[::-1])[1:]

    def _shortcut(self, route: list[int]) -> list[int]:
        """Drop intermediate points whose bypass is clear (string pulling)."""
        out = [route[0]]
        i = 0
        while i < len(route) - 1:
            j = len(route) - 1
            while j > i + 1 and not self.clear[route[i], route[j]]:
                j -= 1
            out.append(route[j])
            i = j
        return out
