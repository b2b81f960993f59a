"""Monte-Carlo tree search over dynamic-graph actions with GP-simulated observations.

Every decision runs UCT (Kocsis & Szepesvári, ECML 2006) from the current pose:

- **Root actions** are the legal nodes of the mission's current dynamic graph.
- **Simulated transitions**: a tree node is a simulated pose; its actions are a new
  candidate set of ``sim_positions`` positions sampled around it as the dynamic graph
  samples (:meth:`~ipp3d.graph.dynamic_graph.GraphBuilder.sample_positions`: uniform by
  volume in the annulus, known-free, straight-line reachable with the safety margin), in
  every yaw, plus turning in place, against the current belief map (which does not change
  in simulation). Moves only end where the margin neighbourhood is already known
  (``known_clearance``), at the root too whenever such a move is legal.
- **Simulated observations**: taking an action fuses an observation at the GP's predicted
  mean (:class:`~ipp3d.planners.rig_tree.BranchGP`), which leaves the mean unchanged and
  shrinks the variance around the simulated path; the step's reward is the expected new
  utility :func:`~ipp3d.planners.rig_tree.information_gain` of the action given the real
  data and the path so far, so a view already taken in simulation is worth nothing.
- **Budget**: a simulated path stops when its cost would exceed the horizon budget
  (``horizon_budget``, capped by the remaining budget); the return is the total gain
  within that budget, so cheap and costly first actions are compared on equal spending.
- **Selection**: UCB1 on min-max normalised returns, with progressive widening (a node
  visited ``N`` times considers its ``ceil(widening * (N + 1) ** widening_exponent)``
  actions of highest gain per cost), since sampled action sets are large.
- **Rollout**: from a new node, random moves (a random reachable position in the
  annulus, a random yaw) for up to ``rollout_depth`` steps within the budget; their
  summed gain is the rollout value.

Receding horizon: the most visited root action is executed (a node index of
``mission.graph``) and the search restarts at the next step.

Compute budget: **at least one simulation** always runs; the planner's
:attr:`~ipp3d.planners.base.AnytimePlanner.clock` is read before every later one, and the
search goes on while less than ``step_time`` has passed since the decision started (the
root's set-up counts). A decision thus overruns ``step_time`` by at most one simulation,
or by the first one when the set-up alone took longer.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from ipp3d.config import require
from ipp3d.mission.mission import Mission
from ipp3d.planners.base import AnytimePlanner, Clock, Decision, SearchConfig, register
from ipp3d.planners.rig_tree import DEFAULT_BETA, BranchGP, information_gain, known_clearance
from ipp3d.world.traversal import segment_clear_with_margin, traversal_buffer
from ipp3d.world.voxels import FREE, UNKNOWN

_BUDGET_EPS = 1e-9
"""Simulated paths stay this far below the remaining budget."""
_YAW_TOL = 1e-6
"""Two yaws closer than this (radians, circularly) are the same heading."""
_MIN_COST = 1e-9
"""Actions cheaper than this are "staying" and never offered."""
_SEED_BITS = 2**63
"""Range of the per-decision seed drawn from the planner's stream."""
_TINY = 1e-300
"""Guards the normalisation of a (practically never) zero sampled direction."""


@numba.njit(cache=True, nogil=True)
def _unknown_near(labels: np.ndarray, i: int, j: int, k: int, margin: int) -> bool:
    """Whether an unknown voxel lies within ``margin`` (Chebyshev) of voxel ``(i, j, k)``."""
    res = labels.shape[0]
    for a in range(max(i - margin, 0), min(i + margin + 1, res)):
        for b in range(max(j - margin, 0), min(j + margin + 1, res)):
            for c in range(max(k - margin, 0), min(k + margin + 1, res)):
                if labels[a, b, c] == UNKNOWN:
                    return True
    return False


@numba.njit(cache=True, nogil=True)
def _sample_reachable(
    labels: np.ndarray,
    origin: np.ndarray,
    normals: np.ndarray,
    uniforms: np.ndarray,
    r0_cubed: float,
    r1_cubed: float,
    margin: int,
    clearance: bool,
    buf: np.ndarray,
    out: np.ndarray,
) -> int:
    """Fill ``out`` with the first reachable known-free samples of the annulus.

    Sample ``t`` has direction ``normals[t]`` and radius ``cbrt(r0^3 + u (r1^3 - r0^3))``
    (uniform by volume); returns how many were found (at most ``len(out)``). With
    ``clearance`` a sample also needs a known ``margin`` neighbourhood (see
    :func:`~ipp3d.planners.rig_tree.known_clearance`).
    """
    res = labels.shape[0]
    point = np.empty(3)
    n = 0
    for t in range(normals.shape[0]):
        nx, ny, nz = normals[t, 0], normals[t, 1], normals[t, 2]
        scale = np.cbrt(r0_cubed + uniforms[t] * (r1_cubed - r0_cubed)) / (
            math.sqrt(nx * nx + ny * ny + nz * nz) + _TINY
        )
        inside = True
        for c in range(3):
            point[c] = origin[c] + normals[t, c] * scale
            inside = inside and 0.0 <= point[c] <= 1.0
        if not inside:
            continue
        i = min(int(point[0] * res), res - 1)
        j = min(int(point[1] * res), res - 1)
        k = min(int(point[2] * res), res - 1)
        if labels[i, j, k] != FREE:
            continue
        if clearance and _unknown_near(labels, i, j, k, margin):
            continue
        if not segment_clear_with_margin(labels, origin, point, FREE, UNKNOWN, margin, buf):
            continue
        out[n] = point
        n += 1
        if n == out.shape[0]:
            break
    return n


@dataclasses.dataclass(frozen=True)
class MCTSConfig(SearchConfig):
    """UCT search settings (per decision); an iteration is one simulation."""

    horizon_budget: float = 0.5
    """Budget of a simulated path (capped by the remaining budget)."""
    exploration: float = 0.5
    """UCB1 exploration constant on returns normalised to [0, 1]."""
    widening: float = 2.0
    """Progressive widening coefficient (actions considered at a node)."""
    widening_exponent: float = 0.5
    """Progressive widening exponent."""
    sim_positions: int = 8
    """Positions sampled per simulated candidate set (K of the simulated graphs)."""
    sim_sample_tries: int = 160
    """Position samples tried per simulated candidate set."""
    max_depth: int = 8
    """Deepest simulated step inside the tree."""
    rollout_depth: int = 4
    """Random steps of a rollout from a new tree node (0 = no rollout)."""
    beta: float = DEFAULT_BETA
    """Exploration weight of the step reward (see
    :func:`~ipp3d.planners.rig_tree.information_gain`)."""
    known_clearance: bool = True
    """Only stop where the ``margin_voxels`` neighbourhood is known (root actions too,
    when any such move is legal; see :func:`~ipp3d.planners.rig_tree.known_clearance`)."""
    max_nodes: int = 4000
    """Tree capacity; the search stops when it is full."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.horizon_budget > 0, "horizon_budget must be > 0")
        require(self.exploration >= 0, "exploration must be >= 0")
        require(self.widening > 0, "widening must be > 0")
        require(0 <= self.widening_exponent <= 1, "widening_exponent must be in [0, 1]")
        require(self.sim_positions >= 1, "sim_positions must be >= 1")
        require(
            self.sim_sample_tries >= self.sim_positions, "need sim_sample_tries >= sim_positions"
        )
        require(self.max_depth >= 1, "max_depth must be >= 1")
        require(self.rollout_depth >= 0, "rollout_depth must be >= 0")
        require(self.beta >= 0, "beta must be >= 0")
        require(self.max_nodes >= self.rollout_depth + 3, "max_nodes must be >= rollout_depth + 3")


class _Node:
    """A simulated pose of the search tree, with its candidate actions once expanded."""

    __slots__ = (
        "children",
        "cost",
        "depth",
        "gain",
        "gid",
        "order",
        "poses",
        "spent",
        "value",
        "visits",
    )

    def __init__(self, gid: int, spent: float, depth: int) -> None:
        self.gid = gid
        """Id of the pose in the :class:`BranchGP` store."""
        self.spent = spent
        """Simulated cost from the root."""
        self.depth = depth
        self.visits = 0
        self.value = 0.0
        """Sum of the returns of the simulations through this node (its edge included)."""
        self.poses: np.ndarray | None = None
        self.cost = np.empty(0)
        self.gain = np.empty(0)
        self.order = np.empty(0, dtype=np.int64)
        """Actions by decreasing gain per cost (the widening order)."""
        self.children: dict[int, _Node] = {}


@register
class MCTSPlanner(AnytimePlanner):
    """UCT over dynamic-graph actions; executes the most visited root action.

    ``step_time`` is checked before each simulation after the first, which always runs
    (see the module docstring); ``clock`` replaces :func:`time.perf_counter` as the time
    source.
    """

    name = "mcts"
    config_class = MCTSConfig
    config: MCTSConfig

    def __init__(self, config: MCTSConfig | None = None, clock: Clock | None = None) -> None:
        super().__init__(config, clock)
        self.last_iterations = 0
        """Simulations of the last decision (diagnostics)."""
        self._buf = traversal_buffer(1)

    def reset(self, mission: Mission, rng: np.random.Generator) -> None:
        super().reset(mission, rng)
        self._buf = traversal_buffer(mission.belief.labels.shape[0])

    def plan(self, mission: Mission) -> Decision:
        cfg = self.config
        deadline = self.deadline(cfg.step_time)
        rng = np.random.default_rng(int(self.rng.integers(_SEED_BITS)))
        self._mission = mission
        self._rng = rng
        self._yaws = np.asarray(mission.config.graph.yaws, dtype=np.float64)
        self._budget = min(cfg.horizon_budget, mission.remaining_budget - _BUDGET_EPS)
        self._gp = BranchGP(
            mission.gp, mission.pose, cfg.max_nodes, cfg.max_depth + cfg.rollout_depth + 1
        )
        self._qmin, self._qmax = math.inf, -math.inf
        root = _Node(0, 0.0, 0)
        g = mission.graph
        legal = np.flatnonzero(g.legal)
        if cfg.known_clearance:
            # moves must stop in a known neighbourhood; turning in place is always safe
            margin = mission.config.graph.margin_voxels
            move = np.linalg.norm(g.poses[legal, :3] - mission.pose.position, axis=1) > 0
            clear = known_clearance(mission.belief.labels, g.poses[legal, :3], margin)
            if (move & clear).any():
                legal = legal[clear | ~move]
        self._set_actions(
            root,
            g.poses[legal],
            g.cost[legal],
            self._gains(mission.graph_mean[legal], mission.graph_var[legal]),
        )
        it = 0
        while self._gp.size < cfg.max_nodes - cfg.rollout_depth - 1:
            if cfg.max_iterations and it >= cfg.max_iterations:
                break
            if it and deadline.expired():
                break
            it += 1
            self._simulate(root)
        self.last_iterations = it
        return int(legal[self._best_root_action(root)])

    # -- search --------------------------------------------------------------------------
    def _simulate(self, root: _Node) -> None:
        """One UCT simulation: select, expand, roll out, back up."""
        cfg = self.config
        path = [root]
        rewards: list[float] = []
        node = root
        tail = 0.0
        while True:
            if node.depth >= cfg.max_depth:
                break
            if node.poses is None:
                self._expand(node)
            if node.order.shape[0] == 0:
                break
            allowed = node.order[: self._widened(node)]
            fresh = [a for a in allowed if int(a) not in node.children]
            if fresh:
                a = int(fresh[0])
                child = self._add_child(node, a)
                path.append(child)
                rewards.append(float(node.gain[a]))
                tail = self._rollout(child)
                break
            a = self._select(node, allowed)
            node = node.children[a]
            path.append(node)
            rewards.append(float(path[-2].gain[a]))
        # back up: each node gets the return from its own edge on
        ret = tail
        for i in range(len(path) - 1, 0, -1):
            ret += rewards[i - 1]
            n = path[i]
            n.visits += 1
            n.value += ret
            q = n.value / n.visits
            self._qmin = min(self._qmin, q)
            self._qmax = max(self._qmax, q)
        root.visits += 1

    def _widened(self, node: _Node) -> int:
        """Number of actions progressive widening lets ``node`` consider."""
        cfg = self.config
        return max(1, math.ceil(cfg.widening * (node.visits + 1) ** cfg.widening_exponent))

    def _select(self, node: _Node, allowed: np.ndarray) -> int:
        """UCB1 among the expanded ``allowed`` children of ``node``."""
        span = self._qmax - self._qmin
        log_n = math.log(max(node.visits, 1))
        best, best_score = -1, -math.inf
        for a in allowed:
            child = node.children[int(a)]
            q = child.value / child.visits
            qn = (q - self._qmin) / span if span > 0 else 0.5
            score = qn + self.config.exploration * math.sqrt(log_n / child.visits)
            if score > best_score:
                best, best_score = int(a), score
        return best

    def _best_root_action(self, root: _Node) -> int:
        """Most visited root action (ties: higher mean return; no search: best heuristic)."""
        if not root.children:
            return int(root.order[0])
        return max(
            root.children,
            key=lambda a: (
                root.children[a].visits,
                root.children[a].value / root.children[a].visits,
            ),
        )

    # -- simulated transitions -----------------------------------------------------------
    def _gains(self, mean: np.ndarray, var: np.ndarray) -> np.ndarray:
        gp = self._mission.config.gp
        return information_gain(mean, var, gp.prior_var, gp.noise_var, self.config.beta)

    def _set_actions(
        self, node: _Node, poses: np.ndarray, cost: np.ndarray, gain: np.ndarray
    ) -> None:
        node.poses, node.cost, node.gain = poses, cost, gain
        node.order = np.argsort(-gain / np.maximum(cost, _MIN_COST), kind="stable")

    def _sample(self, position: np.ndarray, k: int) -> np.ndarray:
        """Up to ``k`` reachable known-free positions in the annulus around ``position``.

        The dynamic graph's sampling (uniform by volume in the annulus, known-free voxel,
        clear straight segment with the safety margin), in one compiled call.
        """
        g = self._mission.config.graph
        tries = self.config.sim_sample_tries
        out = np.empty((k, 3))
        n = _sample_reachable(
            self._mission.belief.labels,
            position,
            self._rng.standard_normal((tries, 3)),
            self._rng.random(tries),
            g.radius_min**3,
            g.radius_max**3,
            g.margin_voxels,
            self.config.known_clearance,
            self._buf,
            out,
        )
        return out[:n]

    def _candidates(self, gid: int, spent: float) -> tuple[np.ndarray, np.ndarray]:
        """Affordable candidate actions around pose ``gid`` (sampled positions x yaws)."""
        gp = self._gp
        pose = gp.pose[gid]
        mission = self._mission
        sampled = self._sample(pose[:3], self.config.sim_positions)
        n_yaw = self._yaws.shape[0]
        poses = np.empty((1 + sampled.shape[0], n_yaw, 4))
        poses[0, :, :3] = pose[:3]
        poses[1:, :, :3] = sampled[:, None, :]
        poses[:, :, 3] = self._yaws
        poses = poses.reshape(-1, 4)
        dist = np.linalg.norm(poses[:, :3] - pose[:3], axis=1)
        turn = np.abs(np.angle(np.exp(1j * (poses[:, 3] - pose[3])))) > _YAW_TOL
        cost = dist + mission.config.graph.yaw_cost * turn
        ok = (cost > _MIN_COST) & (cost <= self._budget - spent)
        return poses[ok], cost[ok]

    def _expand(self, node: _Node) -> None:
        """Sample ``node``'s candidate actions and their gains after its simulated path."""
        poses, cost = self._candidates(node.gid, node.spent)
        if poses.shape[0] == 0:
            self._set_actions(node, poses, cost, np.empty(0))
            return
        mean, var, *_ = self._gp.evaluate(poses, np.full(poses.shape[0], node.gid))
        self._set_actions(node, poses, cost, self._gains(mean, var))

    def _add_child(self, node: _Node, a: int) -> _Node:
        """Create the tree node reached by action ``a`` of ``node`` (fusing its observation)."""
        assert node.poses is not None
        gid = self._fuse(node.gid, node.poses[a])
        child = _Node(gid, node.spent + float(node.cost[a]), node.depth + 1)
        node.children[a] = child
        return child

    def _fuse(self, parent: int, pose: np.ndarray) -> int:
        """Add a simulated observation at ``pose`` after the path ending at ``parent``."""
        p = pose[None, :]
        mean, var, white, emb, c = self._gp.evaluate(p, np.array([parent]))
        return self._gp.add(parent, pose, mean[0], var[0], white[0], emb[0], c[0])

    def _rollout(self, node: _Node) -> float:
        """Summed gain of a random continuation from ``node`` within the budget."""
        cfg = self.config
        if cfg.rollout_depth == 0:
            return 0.0
        gp = self._gp
        mark = gp.size
        gid, spent, total = node.gid, node.spent, 0.0
        yaw_cost = self._mission.config.graph.yaw_cost
        for _ in range(cfg.rollout_depth):
            pose = gp.pose[gid]
            sampled = self._sample(pose[:3], 1)
            if sampled.shape[0] == 0:
                break
            yaw = self._yaws[self._rng.integers(self._yaws.shape[0])]
            turn = abs(math.remainder(yaw - pose[3], 2 * math.pi)) > _YAW_TOL
            cost = float(np.linalg.norm(sampled[0] - pose[:3])) + yaw_cost * turn
            if spent + cost > self._budget:
                break
            nxt = np.array((*sampled[0], yaw))
            mean, var, white, emb, c = gp.evaluate(nxt[None, :], np.array([gid]))
            total += float(self._gains(mean, var)[0])
            spent += cost
            if gp.size >= gp.capacity or gp.depth[gid] >= gp.max_depth:
                break
            gid = gp.add(gid, nxt, mean[0], var[0], white[0], emb[0], c[0])
        gp.truncate(mark)
        return total
