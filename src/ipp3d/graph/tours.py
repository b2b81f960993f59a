"""Open tours over a cost matrix from a fixed start (node 0): coverage tours and TSP moves.

:class:`CoverageTour` picks nodes by greedy insertion: the node with the best new
coverage per extra tour cost goes where it adds the least cost, until the budget is
spent. Each improvement round then re-orders the tour (the shorter of 2-opt on the
current order and nearest neighbour + 2-opt) and fills the freed budget again.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from ipp3d.graph.costs import BUDGET_EPS

TWO_OPT_EPS = 1e-12
"""A 2-opt move must shorten the path by more than this (float noise)."""


def tour_cost(tour: list[int], cost: np.ndarray) -> float:
    """Summed cost of the legs of ``tour``."""
    t = np.asarray(tour)
    return float(cost[t[:-1], t[1:]].sum()) if len(t) > 1 else 0.0


def nearest_neighbour(tour: list[int], cost: np.ndarray) -> list[int]:
    """Nearest-neighbour order of the tour's nodes from its fixed start ``tour[0]``."""
    left = set(tour[1:])
    order = [tour[0]]
    while left:
        rest = np.fromiter(left, dtype=np.int64)
        nxt = int(rest[np.argmin(cost[order[-1], rest])])
        order.append(nxt)
        left.remove(nxt)
    return order


def two_opt(tour: list[int], cost: np.ndarray) -> list[int]:
    """2-opt on an open path with a fixed first node (symmetric costs)."""
    t = list(tour)
    n = len(t)
    improved = True
    while improved:
        improved = False
        for i in range(1, n - 1):
            a = t[i - 1]
            for j in range(i + 1, n):
                b, c = t[i], t[j]
                d = t[j + 1] if j + 1 < n else None
                before = cost[a, b] + (cost[c, d] if d is not None else 0.0)
                after = cost[a, c] + (cost[b, d] if d is not None else 0.0)
                if after < before - TWO_OPT_EPS:
                    t[i : j + 1] = t[i : j + 1][::-1]
                    improved = True
    return t


class CoverageTour:
    """A budgeted coverage tour built step by step (one :meth:`step` per search iteration).

    ``cost``: ``n x n`` leg costs (node 0 is the start); ``vis``: ``(n - 1) x slots``
    coverage of nodes 1.., ``weights`` the value of each slot; ``limit`` the longest tour;
    ``min_cost`` floors the extra cost a node is divided by.
    """

    def __init__(
        self,
        cost: np.ndarray,
        vis: sparse.csr_matrix,
        weights: np.ndarray,
        limit: float,
        min_cost: float,
    ) -> None:
        self.cost, self.vis, self.weights = cost, vis, weights
        self._vis_bool = vis.astype(np.bool_)
        self.limit = limit
        self.min_cost = min_cost
        self.covered = np.zeros(weights.shape[0], dtype=np.bool_)
        self.tour: list[int] = [0]
        self._started = False
        self._done = False

    def step(self) -> bool:
        """Build the first tour, or run one improvement round; False when done."""
        if self._done:
            return False
        if not self._started:
            self._started = True
            self.tour = self._fill(self.tour)
            return True
        best = two_opt(self.tour, self.cost)
        nearest = two_opt(nearest_neighbour(self.tour, self.cost), self.cost)
        if tour_cost(nearest, self.cost) < tour_cost(best, self.cost):
            best = nearest
        if tour_cost(best, self.cost) >= tour_cost(self.tour, self.cost) - BUDGET_EPS:
            self._done = True  # no shorter order: this round was the last
        else:
            self.tour = self._fill(best)
        return True

    def _fill(self, tour: list[int]) -> list[int]:
        """Insert nodes (cheapest position, best gain per cost) while the budget allows."""
        cost = self.cost
        in_tour = np.zeros(cost.shape[0], dtype=np.bool_)
        in_tour[tour] = True
        length = tour_cost(tour, cost)
        while True:
            gain = np.zeros(cost.shape[0])
            gain[1:] = self.vis @ (self.weights * ~self.covered)
            t = np.asarray(tour)
            at_end = cost[t[-1]]
            if len(t) > 1:
                between = cost[t[:-1]] + cost[t[1:]] - cost[t[:-1], t[1:]][:, None]
                insert = np.vstack([between, at_end[None, :]])
            else:
                insert = at_end[None, :]
            where = np.argmin(insert, axis=0)
            extra = insert[where, np.arange(cost.shape[0])]
            ok = ~in_tour & (gain > 0) & np.isfinite(extra) & (length + extra <= self.limit)
            if not ok.any():
                return tour
            ratio = np.where(ok, gain / np.maximum(extra, self.min_cost), -np.inf)
            v = int(np.argmax(ratio))
            tour.insert(int(where[v]) + 1, v)
            in_tour[v] = True
            length += float(extra[v])
            self.covered |= self._vis_bool[v - 1].toarray().ravel()
