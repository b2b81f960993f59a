"""The utility GP after simulated ("fantasised") observations, for planners that look ahead.

Fusing a simulated observation of action ``a`` at its predicted mean leaves the posterior
mean unchanged everywhere, and the posterior variance does not depend on the observed
value; so a simulated path only changes variances, and those follow from the posterior
covariances between the path's poses. :class:`FantasyGP` keeps the mission GP's real data
fixed and stores simulated poses as the nodes of a tree (a search tree, or one chain per
candidate sequence): each node keeps its whitened kernel vector ``L^-1 k(X, a)`` against
the real data and one row of the Cholesky factor of its branch's posterior covariance
(plus noise). Adding a node or querying a pose after a branch of depth ``d`` costs
``O(n^2 + d n)`` for ``n`` real observations, in compiled loops (no BLAS call, so no
thread start-up per query), with the kernel of :mod:`ipp3d.belief.gp`.

With ``B`` the branch before a query ``q``, ``S = k(B, q) - W_B^T w_q`` their posterior
covariance and ``R_B`` the Cholesky factor of ``Sigma_BB + sigma_n^2 I``::

    c = R_B^-1 S,   var(q | data, B) = var(q | data) - |c|^2

Every pivot of ``R_B`` is ``sqrt(var + sigma_n^2) >= sigma_n > 0``, so the factorisation
never fails for finite poses; non-finite poses are refused with an error.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ipp3d._jit_cache import jit
from ipp3d.belief.gp import IncrementalGP, embed_actions, matern_scalar


@jit(nogil=True)
def _forward_solve(chol: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = L^-1 b`` for a lower-triangular ``L``."""
    for i in range(b.shape[0]):
        s = b[i]
        for k in range(i):
            s -= chol[i, k] * out[k]
        out[i] = s / chol[i, i]


@jit(nogil=True)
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
) -> bool:
    """Posterior of the real data at embedded ``queries`` (``q x 5``); False (and nothing
    computed) when a query is not finite.

    ``white[j] = L^-1 k(X, q_j)``, ``mean[j] = white[j] . w``, ``var[j] = s^2 - |white[j]|^2``.
    """
    n = train_x.shape[0]
    for j in range(queries.shape[0]):
        for c in range(5):
            if not math.isfinite(queries[j, c]):
                return False
    for j in range(queries.shape[0]):
        row = white[j]
        ss = 0.0
        mu = 0.0
        for i in range(n):
            d2 = 0.0
            for c in range(5):
                diff = train_x[i, c] - queries[j, c]
                d2 += diff * diff
            s = matern_scalar(math.sqrt(d2) / length_scale, nu, prior_var)
            for k in range(i):
                s -= chol[i, k] * row[k]
            s /= chol[i, i]
            row[i] = s
            ss += s * s
            mu += s * weights[i]
        mean[j] = mu
        var[j] = max(prior_var - ss, 0.0)
    return True


@jit(nogil=True)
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
    """Variance of each query after fusing the branch ending at ``parents[j]`` (module doc)."""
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
            s = matern_scalar(math.sqrt(d2) / length_scale, nu, prior_var)
            for k in range(n):
                s -= white[b, k] * q_white[j, k]
            for k in range(i):
                s -= rows[b, k] * c_out[j, k]
            s /= rows[b, i]
            c_out[j, i] = s
            acc += s * s
        var_out[j] = max(q_var[j] - acc, 0.0)


class Evaluation(NamedTuple):
    """Queries evaluated after their parents' branches (``q`` rows each)."""

    mean: np.ndarray
    """Posterior mean (the simulated observations do not move it)."""
    var: np.ndarray
    """Posterior variance given the real data and the parent's branch."""
    white: np.ndarray
    """``q x n`` whitened kernel vectors against the real data."""
    emb: np.ndarray
    """``q x 5`` embedded poses."""
    c: np.ndarray
    """``q x max_depth`` Cholesky rows against the parent's branch."""


class FantasyGP:
    """The mission GP plus simulated observations along the branches of a tree of poses.

    Node 0 is the root (the robot's pose, already observed: its branch is empty); every
    other node is a simulated observation at its parent's branch end. ``capacity`` bounds
    the nodes, ``max_depth`` the branch length.
    """

    def __init__(
        self, gp: IncrementalGP, root: np.ndarray | tuple[float, ...], capacity: int, max_depth: int
    ) -> None:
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

    def evaluate(self, poses: np.ndarray, parents: np.ndarray) -> Evaluation:
        """Mean and branch-conditioned variance of ``q x 4`` poses after their ``parents``."""
        q = poses.shape[0]
        emb = embed_actions(poses, self._yaw_scale)
        white = np.empty((q, self.n_train))
        mean = np.empty(q)
        var0 = np.empty(q)
        if not _whiten(self._x, self._chol, self._weights, emb, *self._kernel, white, mean, var0):
            raise ValueError("FantasyGP.evaluate: the GP is undefined at non-finite poses")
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
        return Evaluation(mean, var, white, emb, c)

    def add(self, parent: int, pose: np.ndarray, ev: Evaluation, k: int = 0) -> int:
        """Append a child of ``parent`` at ``pose``, query ``k`` of ``ev`` (evaluated after
        ``parent``); returns its id. IndexError when the store or the branch is full."""
        v = self.size
        d = int(self.depth[parent])
        if v >= self.capacity or d >= self.max_depth:
            raise IndexError("fantasy store is full")
        self.pose[v] = pose
        self.emb[v] = ev.emb[k]
        self.white[v] = ev.white[k]
        self.mean[v] = ev.mean[k]
        self.var[v] = ev.var[k]
        self.depth[v] = d + 1
        self.anc[v, :d] = self.anc[parent, :d]
        self.anc[v, d] = v
        self._rows[v, :d] = ev.c[k, :d]
        self._rows[v, d] = math.sqrt(ev.var[k] + self.noise_var)
        self.size = v + 1
        return v

    def full(self, parent: int) -> bool:
        """Whether no child can be added below ``parent`` (store or branch full)."""
        return self.size >= self.capacity or self.depth[parent] >= self.max_depth

    def truncate(self, size: int) -> None:
        """Forget every node added after the first ``size`` (simulated rollouts)."""
        self.size = max(1, min(size, self.size))

    def along_sequences(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance at every step of ``P x H x 4`` action sequences from the root.

        Step ``j`` of a sequence is conditioned on the real data and the sequence's steps
        before ``j`` (fantasised); returns two ``P x H`` arrays. The store is left as it
        was (it needs room for ``P (H - 1)`` more nodes and branches of ``H - 1``).
        """
        n_seq, horizon, _ = actions.shape
        mean = np.empty((n_seq, horizon))
        var = np.empty((n_seq, horizon))
        mark = self.size
        parents = np.zeros(n_seq, dtype=np.int64)
        for h in range(horizon):
            ev = self.evaluate(actions[:, h], parents)
            mean[:, h], var[:, h] = ev.mean, ev.var
            if h + 1 < horizon:
                parents = np.array(
                    [self.add(int(parents[p]), actions[p, h], ev, p) for p in range(n_seq)]
                )
        self.truncate(mark)
        return mean, var


def information_gain(
    mean: np.ndarray, var: np.ndarray, prior_var: float, noise_var: float, info_weight: float
) -> np.ndarray:
    """Information of observing actions with predicted ``mean`` and variance ``var``.

    ``rho = (var - var_after) / sigma^2`` is the relative variance reduction the shot
    causes at its own action (``var_after = var sigma_n^2 / (var + sigma_n^2)``): 1 for a
    view unlike any seen, 0 for a view already taken. The gain is
    ``rho (m+ + info_weight)``: the predicted utility of the *unseen* part of the view
    (targets still to discover) plus ``info_weight`` times the variance reduction
    (exploration: the value of a novel view with no predicted utility). Weighting the
    utility by ``rho`` means that re-observing a known view is worth nothing, however many
    targets it shows.
    """
    rho = var * var / ((var + noise_var) * prior_var)
    return rho * (np.maximum(mean, 0.0) + info_weight)
