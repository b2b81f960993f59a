"""Rapidly-exploring information-gathering tree (RIG-tree), receding horizon.

After Hollinger & Sukhatme, "Sampling-based robotic information gathering algorithms",
IJRR 33(9), 2014, Algorithm 1 (RIG-tree). Every decision grows a tree of poses from the
current pose through **known-free** space:

1. sample a configuration ``x = (p, yaw)``: ``p`` uniform over the known-free voxels of a
   box of half-width ``sample_radius`` around the robot, ``yaw`` from the graph's yaw set
   (with probability ``turn_probability`` the sample is instead an in-place turn at a
   random open node: in a continuous space a pure rotation has measure zero, but it is
   the cheapest new view the robot has);
2. steer the nearest open node towards it by at most ``step_length``;
3. from **every** open node within ``near_radius`` (RIG's near-neighbour "rewiring": the
   information of a branch depends on its whole path, so instead of re-parenting a node
   RIG adds a new node per near neighbour) steer again and keep the edge when the straight
   segment passes the dynamic graph's reachability test (``segment_clear_with_margin``
   against the belief map with ``margin_voxels``, see :mod:`ipp3d.graph.reachability`);
4. each node carries its path cost (distance + ``yaw_cost`` per yaw change, as
   :func:`~ipp3d.graph.dynamic_graph.action_cost`) and the information gathered along its
   branch (:func:`information_gain`, from the mission GP with the branch's earlier poses
   fused as simulated observations, see :class:`BranchGP`);
5. a new node is pruned when a co-located node (within ``prune_radius``, same yaw) has
   lower cost and more information (RIG's PRUNE); nodes whose cost leaves no room for
   another edge within the horizon budget are closed (RIG's ``V_closed``); nodes over
   budget are never added, so every branch is affordable.

The best branch maximises information per cost (``selection: total``: information within
the horizon budget); its **first edge** is executed (a free
:class:`~ipp3d.world.Pose`, flown by :meth:`~ipp3d.mission.Mission.fly_to`) and the tree is
regrown at the next step. Observations are simulated at the node poses only (the
intermediate shots every ``obs_interval`` of travel are not).

Compute budget: the planner's :attr:`~ipp3d.planners.base.AnytimePlanner.clock` is read
**before every sampling iteration, the first included**; the tree grows while less than
``step_time`` has passed since the decision started (the tree set-up counts), so a
decision may run no iteration at all (it then falls back to the best graph node) and
overruns ``step_time`` by at most the iteration in progress.

:class:`BranchGP` is shared with the :mod:`~ipp3d.planners.mcts` planner.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numba
import numpy as np

from ipp3d.belief.gp import IncrementalGP, embed_actions
from ipp3d.config import require
from ipp3d.mission.mission import Mission
from ipp3d.planners.base import AnytimePlanner, Clock, Decision, SearchConfig, register
from ipp3d.world.pose import Pose
from ipp3d.world.traversal import segment_clear_with_margin, traversal_buffer
from ipp3d.world.voxels import FREE, UNKNOWN

_SQRT3 = math.sqrt(3.0)
_SQRT5 = math.sqrt(5.0)
_YAW_TOL = 1e-6
"""Two yaws closer than this (radians, circularly) are the same heading."""
_BUDGET_EPS = 1e-9
"""Branches stay this far below the remaining budget (float noise in the mission's sum)."""
_MIN_MOVE = 1e-6
"""Edges shorter than this are treated as turns in place (or dropped when the yaw is kept)."""
_SEED_BITS = 2**63
"""Range of the per-decision seed drawn from the planner's stream."""


# -- GP with simulated observations along a branch ------------------------------------------
@numba.njit(cache=True, nogil=True)
def _matern(r: float, nu: float, prior_var: float) -> float:
    if nu == 0.5:
        return prior_var * math.exp(-r)
    if nu == 1.5:
        s = _SQRT3 * r
        return prior_var * (1.0 + s) * math.exp(-s)
    s = _SQRT5 * r
    return prior_var * (1.0 + s + s * s / 3.0) * math.exp(-s)


@numba.njit(cache=True, nogil=True)
def _forward_solve(chol: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = L^-1 b`` for a lower-triangular ``L``."""
    for i in range(b.shape[0]):
        s = b[i]
        for k in range(i):
            s -= chol[i, k] * out[k]
        out[i] = s / chol[i, i]


@numba.njit(cache=True, nogil=True)
def _whiten(
    train_x: np.ndarray,
    chol: np.ndarray,
    weights: np.ndarray,
    queries: np.ndarray,
    length_scale: float,
    nu: float,
    prior_var: float,
    white: np.ndarray,
    mean: np.ndarray,
    var: np.ndarray,
) -> None:
    """Posterior of the real data at embedded ``queries`` (``q x 5``).

    ``white[j] = L^-1 k(X, q_j)``, ``mean[j] = white[j] . w``, ``var[j] = s^2 - |white[j]|^2``.
    """
    n = train_x.shape[0]
    for j in range(queries.shape[0]):
        row = white[j]
        ss = 0.0
        mu = 0.0
        for i in range(n):
            d2 = 0.0
            for c in range(5):
                diff = train_x[i, c] - queries[j, c]
                d2 += diff * diff
            s = _matern(math.sqrt(d2) / length_scale, nu, prior_var)
            for k in range(i):
                s -= chol[i, k] * row[k]
            s /= chol[i, i]
            row[i] = s
            ss += s * s
            mu += s * weights[i]
        mean[j] = mu
        var[j] = max(prior_var - ss, 0.0)


@numba.njit(cache=True, nogil=True)
def _condition(
    white: np.ndarray,
    emb: np.ndarray,
    anc: np.ndarray,
    rows: np.ndarray,
    depth: np.ndarray,
    parents: np.ndarray,
    q_white: np.ndarray,
    q_emb: np.ndarray,
    q_var: np.ndarray,
    length_scale: float,
    nu: float,
    prior_var: float,
    c_out: np.ndarray,
    var_out: np.ndarray,
) -> None:
    """Variance of each query after fusing the branch ending at ``parents[j]``.

    With ``B`` the branch nodes, ``S = k(B, q) - W_B w_q`` their posterior covariance with
    the query and ``R_B`` the Cholesky factor of ``Sigma_BB + sigma_n^2 I`` (stored row by
    row in ``rows``): ``c = R_B^-1 S`` and ``var = var_q - |c|^2``.
    """
    n = white.shape[1]
    for j in range(parents.shape[0]):
        p = parents[j]
        acc = 0.0
        for i in range(depth[p]):
            b = anc[p, i]
            d2 = 0.0
            for c in range(5):
                diff = emb[b, c] - q_emb[j, c]
                d2 += diff * diff
            s = _matern(math.sqrt(d2) / length_scale, nu, prior_var)
            for k in range(n):
                s -= white[b, k] * q_white[j, k]
            for k in range(i):
                s -= rows[b, k] * c_out[j, k]
            s /= rows[b, i]
            c_out[j, i] = s
            acc += s * s
        var_out[j] = max(q_var[j] - acc, 0.0)


@numba.njit(cache=True, nogil=True)
def _segments_clear(
    labels: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    check: np.ndarray,
    margin: int,
    buf: np.ndarray,
    out: np.ndarray,
) -> None:
    """``out[i]`` = the segment ``starts[i] -> ends[i]`` passes the dynamic graph's
    reachability test (known free, no known obstacle within ``margin``); only where
    ``check[i]``."""
    for i in range(starts.shape[0]):
        if check[i]:
            out[i] = segment_clear_with_margin(
                labels, starts[i], ends[i], FREE, UNKNOWN, margin, buf
            )


class BranchGP:
    """The mission GP plus simulated observations along the branches of a search tree.

    Fusing a simulated observation of action ``a`` at its predicted mean leaves the
    posterior mean unchanged everywhere, and the posterior variance does not depend on
    the observed value; so a branch only changes variances, and those follow from the
    posterior covariances between the branch's poses. Each node stores its whitened
    kernel vector ``L^-1 k(X, a)`` against the real data and one row of the Cholesky
    factor of its branch's posterior covariance (plus noise), so adding a node or
    querying a pose after a branch of depth ``d`` costs ``O(n^2 + d n)`` for ``n`` real
    observations, instead of copying and growing the GP (``O(n^2)`` memory per node).
    Everything runs in compiled loops: no BLAS call, so no thread start-up per query.

    Node 0 is the root (the robot's pose, already observed: its branch is empty).
    """

    def __init__(self, gp: IncrementalGP, root: Pose, capacity: int, max_depth: int) -> None:
        cfg = gp.config
        self.prior_var = cfg.prior_var
        self.noise_var = cfg.noise_var
        self._yaw_scale = cfg.yaw_scale
        self._kernel = (cfg.length_scale, cfg.nu, cfg.prior_var)
        n = gp.n
        self.n_train = n
        self._x = np.ascontiguousarray(gp.train_x)
        self._chol = np.ascontiguousarray(gp.cholesky)
        self._weights = np.empty(n)
        _forward_solve(self._chol, np.ascontiguousarray(gp.train_y), self._weights)
        self.capacity = capacity
        self.max_depth = max_depth
        self.pose = np.empty((capacity, 4))
        self.emb = np.empty((capacity, 5))
        self.white = np.empty((capacity, n))
        self.mean = np.empty(capacity)
        self.var = np.empty(capacity)
        """Variance at the node given the real data and its branch before it."""
        self.depth = np.zeros(capacity, dtype=np.int64)
        self.anc = np.zeros((capacity, max(max_depth, 1)), dtype=np.int64)
        """``anc[v, :depth[v]]``: the branch of ``v`` from depth 1 down to ``v`` itself."""
        self._rows = np.zeros((capacity, max(max_depth, 1)))
        self.size = 1
        self.pose[0] = root
        self.emb[0] = embed_actions(np.asarray(root), self._yaw_scale)[0]
        self.mean[0], self.var[0] = 0.0, 0.0
        self.white[0] = 0.0

    def evaluate(
        self, poses: np.ndarray, parents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Mean and branch-conditioned variance of ``q x 4`` poses after their ``parents``.

        Returns ``(mean, var, white, emb, c)``; the last three are what :meth:`add` needs.
        """
        q = poses.shape[0]
        emb = embed_actions(poses, self._yaw_scale)
        white = np.empty((q, self.n_train))
        mean = np.empty(q)
        var0 = np.empty(q)
        _whiten(self._x, self._chol, self._weights, emb, *self._kernel, white, mean, var0)
        c = np.zeros((q, self.anc.shape[1]))
        var = np.empty(q)
        _condition(
            self.white,
            self.emb,
            self.anc,
            self._rows,
            self.depth,
            np.asarray(parents, dtype=np.int64),
            white,
            emb,
            var0,
            *self._kernel,
            c,
            var,
        )
        return mean, var, white, emb, c

    def add(
        self,
        parent: int,
        pose: np.ndarray,
        mean: float,
        var: float,
        white: np.ndarray,
        emb: np.ndarray,
        c: np.ndarray,
    ) -> int:
        """Append a child of ``parent`` (values from :meth:`evaluate`); returns its id."""
        v = self.size
        d = int(self.depth[parent])
        if v >= self.capacity or d >= self.max_depth:
            raise IndexError("branch store is full")
        self.pose[v] = pose
        self.emb[v] = emb
        self.white[v] = white
        self.mean[v] = mean
        self.var[v] = var
        self.depth[v] = d + 1
        self.anc[v, :d] = self.anc[parent, :d]
        self.anc[v, d] = v
        self._rows[v, :d] = c[:d]
        self._rows[v, d] = math.sqrt(var + self.noise_var)
        self.size = v + 1
        return v

    def truncate(self, size: int) -> None:
        """Forget every node added after the first ``size`` (simulated rollouts)."""
        self.size = max(1, min(size, self.size))


DEFAULT_BETA = 0.02
"""Default exploration weight. Utilities are visible-target counts over the expected
number of targets, about 0.01-0.1 for a view of fruit, so 0.02 makes a novel view of a
fruit-rich tree worth a few novel views of empty space (measured best of 0.005-1)."""


def information_gain(
    mean: np.ndarray, var: np.ndarray, prior_var: float, noise_var: float, beta: float
) -> np.ndarray:
    """Information of observing actions with predicted ``mean`` and variance ``var``.

    ``rho = (var - var_after) / sigma^2`` is the relative variance reduction the shot
    causes at its own action (``var_after = var sigma_n^2 / (var + sigma_n^2)``): 1 for a
    view unlike any seen, 0 for a view already taken. The gain is ``rho (m+ + beta)``:
    the predicted utility of the *unseen* part of the view (targets still to discover) plus
    ``beta`` times the variance reduction (exploration), in the spirit of the mission's
    UCB set ``m + beta k(a, a)`` (SPEC section 3). Weighting the utility by ``rho`` means
    that re-observing a known view is worth nothing, however many targets it shows.
    """
    rho = var * var / ((var + noise_var) * prior_var)
    return rho * (np.maximum(mean, 0.0) + beta)


# -- free-space sampling --------------------------------------------------------------------
def known_clearance(labels: np.ndarray, points: np.ndarray, margin: int) -> np.ndarray:
    """Whether every voxel within ``margin`` (Chebyshev) of each point is known (``m x 3``).

    The reachability test lets a segment end next to unknown space, which may turn out
    to be an obstacle once the robot is there: it then sits inside the safety margin and
    most directions are blocked. The search planners instead stop only where the whole
    margin neighbourhood has been seen, like next-best-view planners that keep the
    robot's bounding box in known free space. Voxels outside the grid count as known.
    """
    res = labels.shape[0]
    idx = np.minimum((np.asarray(points) * res).astype(np.int64), res - 1)
    r = np.arange(-margin, margin + 1)
    offsets = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
    nb = idx[:, None, :] + offsets[None, :, :]
    inside = np.all((nb >= 0) & (nb < res), axis=2)
    nb = np.clip(nb, 0, res - 1)
    unknown = (labels[nb[..., 0], nb[..., 1], nb[..., 2]] == UNKNOWN) & inside
    return ~unknown.any(axis=1)


class FreeSampler:
    """Uniform samples over the known-free voxels of an axis-aligned box (batched)."""

    def __init__(
        self,
        labels: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        rng: np.random.Generator,
        batch: int,
        max_batches: int,
    ) -> None:
        self._labels = labels
        self._res = labels.shape[0]
        self._lo, self._span = lo, hi - lo
        self._rng = rng
        self._batch = batch
        self._max_batches = max_batches
        self._pool = np.empty((0, 3))
        self._next = 0
        self.exhausted = False

    def draw(self) -> np.ndarray | None:
        """One known-free position, or None when repeated batches found none."""
        if self._next >= self._pool.shape[0]:
            self._refill()
            if self._next >= self._pool.shape[0]:
                return None
        p = self._pool[self._next]
        self._next += 1
        return p

    def _refill(self) -> None:
        if self.exhausted:
            return
        res = self._res
        for _ in range(self._max_batches):
            cand = self._lo + self._rng.random((self._batch, 3)) * self._span
            idx = np.minimum((cand * res).astype(np.int64), res - 1)
            keep = self._labels[idx[:, 0], idx[:, 1], idx[:, 2]] == FREE
            if keep.any():
                self._pool = cand[keep]
                self._next = 0
                return
        self.exhausted = True


# -- the planner ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class RIGTreeConfig(SearchConfig):
    """RIG-tree search settings (per decision); an iteration is one tree sample."""

    horizon_budget: float = 0.5
    """Budget B of the tree: no branch costs more (nor more than the remaining budget)."""
    step_length: float = 0.2
    """Steering distance Delta: the longest edge."""
    near_radius: float = 0.3
    """Radius of RIG's near-neighbour set (a new node is tried from each)."""
    max_near: int = 6
    """At most this many (closest) near neighbours per iteration."""
    sample_radius: float = 0.5
    """Half-width of the sampling box around the robot (clipped to the workspace)."""
    turn_probability: float = 0.2
    """Fraction of samples that are in-place turns at a random open node."""
    prune_radius: float = 0.02
    """Co-location radius of the PRUNE test (about a voxel)."""
    beta: float = DEFAULT_BETA
    """Exploration weight of :func:`information_gain` (value of a novel view with no
    predicted utility)."""
    selection: Literal["ratio", "total"] = "ratio"
    """Best branch: most information per unit cost, or most information within budget."""
    known_clearance: bool = True
    """Only stop where the ``margin_voxels`` neighbourhood is already known (see
    :func:`known_clearance`)."""
    max_nodes: int = 3000
    """Tree capacity; growth stops when it is full."""
    max_depth: int = 24
    """Longest branch in edges (bounds the per-node Cholesky row)."""
    sample_batch: int = 256
    """Positions drawn per vectorised batch of the free-space sampler."""
    max_sample_batches: int = 20
    """Batches tried before the sampler gives up (no known-free space in the box)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.horizon_budget > 0, "horizon_budget must be > 0")
        require(self.step_length > 0, "step_length must be > 0")
        require(
            self.near_radius >= self.step_length,
            "near_radius must be >= step_length (the steered node's own parent is near)",
        )
        require(self.max_near >= 1, "max_near must be >= 1")
        require(self.sample_radius > 0, "sample_radius must be > 0")
        require(0 <= self.turn_probability <= 1, "turn_probability must be in [0, 1]")
        require(self.prune_radius >= 0, "prune_radius must be >= 0")
        require(self.beta >= 0, "beta must be >= 0")
        require(self.max_nodes >= 2, "max_nodes must be >= 2")
        require(self.max_depth >= 1, "max_depth must be >= 1")
        require(self.sample_batch >= 1, "sample_batch must be >= 1")
        require(self.max_sample_batches >= 1, "max_sample_batches must be >= 1")


class _Tree:
    """RIG-tree node arrays for one decision (positions, yaw index, cost, information)."""

    def __init__(self, gp: BranchGP, root_yaw: int, capacity: int) -> None:
        self.gp = gp
        self.pos = gp.pose[:, :3]
        self.yaw = np.full(capacity, -1, dtype=np.int64)
        self.yaw[0] = root_yaw
        self.cost = np.zeros(capacity)
        self.info = np.zeros(capacity)
        self.closed = np.zeros(capacity, dtype=np.bool_)


@register
class RIGTreePlanner(AnytimePlanner):
    """RIG-tree in known-free space with GP information gain; executes the best first edge.

    ``step_time`` is checked before each sampling iteration, the first included (see the
    module docstring); ``clock`` replaces :func:`time.perf_counter` as the time source.
    """

    name = "rig-tree"
    config_class = RIGTreeConfig
    config: RIGTreeConfig

    def __init__(self, config: RIGTreeConfig | None = None, clock: Clock | None = None) -> None:
        super().__init__(config, clock)
        self._buf = traversal_buffer(1)
        self.last_iterations = 0
        """Sampling iterations of the last decision (diagnostics)."""
        self.last_nodes = 0
        """Tree size after the last decision (diagnostics)."""

    def reset(self, mission: Mission, rng: np.random.Generator) -> None:
        super().reset(mission, rng)
        self._buf = traversal_buffer(mission.belief.labels.shape[0])

    def plan(self, mission: Mission) -> Decision:
        cfg = self.config
        deadline = self.deadline(cfg.step_time)
        # a fresh stream per decision: how far one search got never shifts the next one
        rng = np.random.default_rng(int(self.rng.integers(_SEED_BITS)))
        gcfg = mission.config.graph
        yaws = np.asarray(gcfg.yaws, dtype=np.float64)
        labels = mission.belief.labels
        root = mission.pose
        budget = min(cfg.horizon_budget, mission.remaining_budget - _BUDGET_EPS)
        min_edge = min(gcfg.yaw_cost, cfg.step_length) if gcfg.yaw_cost > 0 else _MIN_MOVE
        gp = BranchGP(mission.gp, root, cfg.max_nodes, cfg.max_depth)
        tree = _Tree(gp, _yaw_index(yaws, root.yaw), cfg.max_nodes)
        tree.closed[0] = budget < min_edge
        p0 = root.position
        sampler = FreeSampler(
            labels,
            np.maximum(p0 - cfg.sample_radius, 0.0),
            np.minimum(p0 + cfg.sample_radius, 1.0),
            rng,
            cfg.sample_batch,
            cfg.max_sample_batches,
        )
        it = 0
        while gp.size < cfg.max_nodes and not tree.closed[: gp.size].all():
            if cfg.max_iterations and it >= cfg.max_iterations:
                break
            if deadline.expired():
                break
            it += 1
            if not self._iterate(tree, sampler, rng, labels, yaws, budget, min_edge, mission):
                break
        self.last_iterations, self.last_nodes = it, gp.size
        best = self._best_node(tree)
        if best is None:
            return _fallback(mission, cfg.beta)
        first = int(gp.anc[best, 0])
        return Pose(*(float(v) for v in gp.pose[first]))

    def _iterate(
        self,
        tree: _Tree,
        sampler: FreeSampler,
        rng: np.random.Generator,
        labels: np.ndarray,
        yaws: np.ndarray,
        budget: float,
        min_edge: float,
        mission: Mission,
    ) -> bool:
        """One RIG-tree sampling iteration; False when no free space can be sampled."""
        cfg = self.config
        gp = tree.gp
        n = gp.size
        open_ids = np.flatnonzero(~tree.closed[:n])
        yaw_i = int(rng.integers(yaws.shape[0]))
        if rng.random() < cfg.turn_probability:
            # an in-place turn at a random open node
            feasible = tree.pos[open_ids[rng.integers(open_ids.shape[0])]].copy()
        else:
            sample = sampler.draw()
            if sample is None:
                return False
            d2 = np.sum((tree.pos[open_ids] - sample) ** 2, axis=1)
            nearest = tree.pos[open_ids[np.argmin(d2)]]
            feasible = _steer(nearest[None, :], sample, cfg.step_length)[0][0]
        d2 = np.sum((tree.pos[open_ids] - feasible) ** 2, axis=1)
        near_mask = d2 <= cfg.near_radius**2
        near = open_ids[near_mask]
        if near.shape[0] > cfg.max_near:
            near = near[np.argsort(d2[near_mask], kind="stable")[: cfg.max_near]]
        # one candidate edge from every near node, steered towards the feasible point
        starts = tree.pos[near]
        x_new, dist = _steer(starts, feasible, cfg.step_length)
        turns = tree.yaw[near] != yaw_i
        in_place = dist < _MIN_MOVE
        x_new[in_place] = starts[in_place]
        dist[in_place] = 0.0
        cost = tree.cost[near] + dist + mission.config.graph.yaw_cost * turns
        keep = (turns | ~in_place) & (cost <= budget)
        ok = np.ones(near.shape[0], dtype=np.bool_)
        _segments_clear(
            labels,
            starts,
            x_new,
            keep & ~in_place,
            mission.config.graph.margin_voxels,
            self._buf,
            ok,
        )
        keep &= ok
        if cfg.known_clearance:
            keep &= in_place | known_clearance(labels, x_new, mission.config.graph.margin_voxels)
        if not keep.any():
            return True
        parents, cost = near[keep], cost[keep]
        poses = np.empty((parents.shape[0], 4))
        poses[:, :3] = x_new[keep]
        poses[:, 3] = yaws[yaw_i]
        mean, var, white, emb, c = gp.evaluate(poses, parents)
        info = tree.info[parents] + information_gain(
            mean, var, gp.prior_var, gp.noise_var, cfg.beta
        )
        # RIG's PRUNE against the tree and against this iteration's earlier new nodes
        # (dominance is transitive, so the earlier ones need not have survived)
        pruned = self._dominated(tree, poses[:, :3], yaw_i, cost, info)
        q = parents.shape[0]
        if q > 1:
            d2 = np.sum((poses[None, :, :3] - poses[:, None, :3]) ** 2, axis=2)
            earlier = np.tri(q, k=-1, dtype=np.bool_).T
            dom = (
                earlier
                & (d2 <= cfg.prune_radius**2)
                & (cost[:, None] <= cost[None, :])
                & (info[:, None] >= info[None, :])
            )
            pruned |= dom.any(axis=0)
        for k in np.flatnonzero(~pruned):
            if gp.size >= cfg.max_nodes:
                break
            v = gp.add(int(parents[k]), poses[k], mean[k], var[k], white[k], emb[k], c[k])
            tree.yaw[v] = yaw_i
            tree.cost[v] = cost[k]
            tree.info[v] = info[k]
            tree.closed[v] = cost[k] + min_edge > budget or gp.depth[v] >= cfg.max_depth
        return True

    def _dominated(
        self,
        tree: _Tree,
        pos: np.ndarray,
        yaw: int,
        cost: np.ndarray,
        info: np.ndarray,
    ) -> np.ndarray:
        """RIG's PRUNE: for each new node, whether a co-located node of the tree with the
        same yaw is at least as cheap and as informative."""
        n = tree.gp.size
        same = tree.yaw[1:n] == yaw
        d2 = np.sum((tree.pos[1:n][None, :, :] - pos[:, None, :]) ** 2, axis=2)
        dom = (
            (d2 <= self.config.prune_radius**2)
            & same
            & (tree.cost[1:n] <= cost[:, None])
            & (tree.info[1:n] >= info[:, None])
        )
        return dom.any(axis=1)

    def _best_node(self, tree: _Tree) -> int | None:
        """The node ending the best branch (None when the tree has no edge)."""
        n = tree.gp.size
        if n <= 1:
            return None
        if self.config.selection == "ratio":
            score = tree.info[1:n] / np.maximum(tree.cost[1:n], _MIN_MOVE)
        else:
            score = tree.info[1:n]
        return 1 + int(np.argmax(score))


def _steer(starts: np.ndarray, goal: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points at most ``step`` from each of ``starts`` (``m x 3``) towards ``goal``.

    Returns the points and their distances from the starts.
    """
    delta = goal - starts
    dist = np.sqrt(np.sum(delta * delta, axis=1))
    scale = np.minimum(1.0, step / np.maximum(dist, _MIN_MOVE))
    return starts + delta * scale[:, None], dist * scale


def _yaw_index(yaws: np.ndarray, yaw: float) -> int:
    """Index of ``yaw`` in the yaw set, or -1 when the robot faces another direction."""
    diff = np.abs(np.angle(np.exp(1j * (yaws - yaw))))
    i = int(np.argmin(diff))
    return i if diff[i] <= _YAW_TOL else -1


def _fallback(mission: Mission, beta: float) -> Decision:
    """Best legal dynamic-graph node by information per cost (when the tree is empty)."""
    g = mission.graph
    cfg = mission.config.gp
    gain = information_gain(
        mission.graph_mean, mission.graph_var, cfg.prior_var, cfg.noise_var, beta
    )
    score = np.where(g.legal, gain / np.maximum(g.cost, _MIN_MOVE), -np.inf)
    return int(np.argmax(score))
