"""CMA-ES over a short sequence of continuous waypoints, receding horizon (SPEC §8).

Each decision optimises ``horizon`` hops ``(dx, dy, dz, yaw)`` from the current pose with
CMA-ES (the ``cma`` package). A hop's offset is projected onto the dynamic graph's
annulus (its length clipped to ``[graph.radius_min, graph.radius_max]``), so every
waypoint moves like a graph action; an offset shorter than
``TURN_FRACTION * graph.radius_min`` is a turn in place (zero length), the graph's
cheapest action. Yaw is optimised as a continuous angle and snapped to the nearest yaw
of ``graph.yaws`` before it is evaluated, so the objective scores exactly the poses
that would be flown (and yaw changes cost ``graph.yaw_cost``).

Objective (maximised): the GP-UCB utility gathered at the waypoints per unit cost::

    J = sum_j (m(a_j) + beta * sqrt(v_j)) / max(sum_j cost_j, min_cost)

where ``v_j`` is the posterior variance at ``a_j`` after fantasised observations at
``a_1 .. a_{j-1}`` (the sequential Cholesky of the joint posterior covariance), so a
later waypoint next to an earlier one is not counted twice. A sequence is infeasible
when a waypoint leaves the unit cube, a hop neither moves nor turns, a segment is not
known-free with ``graph.margin_voxels`` of clearance in the belief map (the first hop
out of a voxel that is itself within the margin of a known obstacle needs known-free
voxels only: collision-free still, and the way out of a pocket the graph cannot
leave), or its cost exceeds the remaining budget. Infeasible sequences score
``infeasible_penalty`` plus the number of violations (so the search is pushed towards
feasibility). The horizon shrinks near the
end of the budget to what can still be afforded.

Only the first waypoint is executed (returned as a :class:`~ipp3d.world.Pose`); it is
re-checked before it is returned. If no feasible sequence was found, the planner falls
back to the best legal node of ``mission.graph`` by one-step UCB per cost (the
``greedy`` score) and returns its index. The search stops after ``max_iterations``
generations (0 = no limit) or when the next generation is **predicted** to overrun
``step_time``: with the planner's :attr:`~ipp3d.planners.base.AnytimePlanner.clock` read
before each generation, one starts only while the time since the decision started (the
scoring of the start sequences counts) plus the duration of the previous generation is at
most ``step_time`` (the first generation only needs time left). A decision may thus run
no generation (the best start sequence is then the result); with a generation limit and
ample time it is deterministic for a fixed seed. All sampling comes from the planner's
generator (``cma`` gets it as its ``randn``; the global NumPy RNG is never touched) and
``cma`` writes no files.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from contextlib import AbstractContextManager, nullcontext
from typing import Any

import numpy as np

from ipp3d.belief.gp import IncrementalGP, embed_actions, matern
from ipp3d.config import require
from ipp3d.errors import ConfigError
from ipp3d.mission.mission import Mission
from ipp3d.planners.base import AnytimePlanner, Clock, Decision, SearchConfig, register
from ipp3d.planners.greedy import GreedyConfig, GreedyPlanner
from ipp3d.world.pose import Pose
from ipp3d.world.traversal import segment_clear_with_margin, traversal_buffer
from ipp3d.world.voxels import FREE, UNKNOWN

_DIMS_PER_HOP = 4
"""Decision variables per waypoint: offset x, y, z and yaw."""
_TINY = 1e-12
_JITTER = 1e-10
"""Added to the fantasy covariance diagonal for a stable Cholesky."""
_UNLIMITED_GENERATIONS = 10**9
"""``maxiter`` handed to cma; the planner stops the loop itself."""
_QUARTER_TURN = 0.5 * math.pi
"""Yaw change per hop of the shuttle starts."""
TURN_FRACTION = 0.5
"""A hop offset shorter than this fraction of ``graph.radius_min`` turns in place."""


@dataclasses.dataclass(frozen=True)
class CmaesConfig(SearchConfig):
    """Search horizon, objective weights and the compute budget of each decision; an
    iteration is one CMA-ES generation."""

    step_time: float = 1.0
    """Compute budget per decision in seconds; a generation starts only if the previous
    one's duration still fits in it."""
    horizon: int = 2
    """Waypoints per optimised sequence (only the first is executed). Two scored best on
    the benchmark worlds; longer sequences dilute the per-cost objective."""
    beta: float = 1.0
    """Weight of the posterior standard deviation in the UCB utility."""
    popsize: int = 0
    """Population per generation (0 = cma's default ``4 + floor(3 ln(4 * horizon))``)."""
    sigma0: float = 1.0
    """Initial step size; coordinates are scaled by ``position_std`` and ``yaw_std``."""
    position_std: float = 0.1
    """Initial standard deviation of each hop offset coordinate (workspace units)."""
    yaw_std: float = 1.0
    """Initial standard deviation of each yaw (radians)."""
    min_cost: float = 1e-3
    """Costs are floored at this value when dividing utility by cost."""
    infeasible_penalty: float = 1e3
    """Objective of an infeasible sequence, plus one per violation."""
    graph_starts: int = 3
    """Best graph nodes turned into candidate initial sequences (see ``_starts``)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.horizon >= 1, "horizon must be >= 1")
        require(self.beta >= 0, "beta must be >= 0")
        require(self.popsize == 0 or self.popsize >= 2, "popsize must be 0 or >= 2")
        require(self.sigma0 > 0, "sigma0 must be > 0")
        require(self.position_std > 0, "position_std must be > 0")
        require(self.yaw_std > 0, "yaw_std must be > 0")
        require(self.min_cost > 0, "min_cost must be > 0")
        require(self.infeasible_penalty > 0, "infeasible_penalty must be > 0")
        require(self.graph_starts >= 0, "graph_starts must be >= 0")


class Sequences:
    """A population of decoded hop sequences (all arrays ``P x H ...``)."""

    def __init__(self, x: np.ndarray, mission: Mission, yaws: np.ndarray) -> None:
        graph = mission.config.graph
        hops = np.asarray(x, dtype=np.float64).reshape(x.shape[0], -1, _DIMS_PER_HOP)
        offset = hops[..., :3]
        norm = np.linalg.norm(offset, axis=-1, keepdims=True)
        direction = offset / np.maximum(norm, _TINY)
        length = np.clip(norm[..., 0], graph.radius_min, graph.radius_max)
        self.length = np.where(norm[..., 0] < TURN_FRACTION * graph.radius_min, 0.0, length)
        self.positions = mission.pose.position + np.cumsum(
            direction * self.length[..., None], axis=1
        )
        self.yaws = _snap(hops[..., 3], yaws)
        previous = np.concatenate(
            [np.full((x.shape[0], 1), mission.pose.yaw), self.yaws[:, :-1]], axis=1
        )
        turn = np.abs(np.angle(np.exp(1j * (self.yaws - previous)))) > _TINY
        self.cost = self.length + graph.yaw_cost * turn
        self.total_cost = self.cost.sum(axis=1)
        self.stays = (self.length == 0.0) & ~turn
        """``P x H``: the hop neither moves nor turns (not an action)."""

    @property
    def actions(self) -> np.ndarray:
        """``P x H x 4`` actions ``(x, y, z, yaw)``."""
        return np.concatenate([self.positions, self.yaws[..., None]], axis=-1)


@register
class CmaesPlanner(AnytimePlanner):
    """Receding-horizon CMA-ES on GP-UCB per cost (see the module docstring).

    ``step_time`` is checked before each generation against the time spent plus the
    previous generation's duration; ``clock`` replaces :func:`time.perf_counter` as the
    time source.
    """

    name = "cmaes"
    config_class = CmaesConfig
    config: CmaesConfig

    def __init__(self, config: CmaesConfig | None = None, clock: Clock | None = None) -> None:
        super().__init__(config, clock)
        try:
            import cma  # heavy (imports scipy.stats and matplotlib): only when used
        except ImportError:  # pragma: no cover - depends on the environment
            raise ConfigError(
                "the cmaes planner needs the 'cma' package (pip install cma)"
            ) from None
        self._cma = cma
        self._fallback = GreedyPlanner(
            GreedyConfig(beta=self.config.beta, min_cost=self.config.min_cost)
        )
        self._warm: np.ndarray | None = None
        self._warm_target: Pose | None = None
        self._buf: np.ndarray | None = None
        self.last_generations = 0
        """CMA-ES generations run by the last decision."""
        self.last_fallback = False
        """Whether the last decision fell back to the graph."""
        self._threads = _blas_controller()

    def _blas_threads(self) -> AbstractContextManager[Any]:
        """Single-threaded BLAS while searching (see :func:`_blas_controller`)."""
        if self._threads is None:
            return nullcontext()
        return self._threads.limit(limits=1, user_api="blas")

    def reset(self, mission: Mission, rng: np.random.Generator) -> None:
        super().reset(mission, rng)
        self._warm, self._warm_target = None, None
        self._buf = traversal_buffer(mission.world.resolution)

    # -- deciding ------------------------------------------------------------------------
    def plan(self, mission: Mission) -> Decision:
        with self._blas_threads():
            return self._plan(mission)

    def _plan(self, mission: Mission) -> Decision:
        cfg = self.config
        deadline = self.deadline(cfg.step_time)
        if self._buf is None or self._buf.shape[0] < 3 * mission.world.resolution + 3:
            self._buf = traversal_buffer(mission.world.resolution)
        horizon = self._horizon(mission)
        yaws = np.asarray(mission.config.graph.yaws, dtype=np.float64)
        starts = self._starts(mission, horizon)
        f_starts = self.objective(mission, starts, yaws)
        k0 = int(np.argmin(f_starts))
        x0 = starts[k0]
        best_x, best_f = x0.copy(), float(f_starts[k0])
        stds = [cfg.position_std] * 3 + [cfg.yaw_std]
        opts: dict[str, Any] = {
            "randn": self._randn,
            "seed": math.nan,
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "CMA_stds": stds * horizon,
            "maxiter": _UNLIMITED_GENERATIONS,
        }
        if cfg.popsize:
            opts["popsize"] = cfg.popsize
        generations = 0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # cma warns on flat fitness and such
            es = self._cma.CMAEvolutionStrategy(x0, cfg.sigma0, opts)
            generation_s = 0.0
            while not es.stop():
                if cfg.max_iterations and generations >= cfg.max_iterations:
                    break
                if deadline.elapsed() + generation_s > deadline.seconds:
                    break
                t_gen = self.clock()
                population = np.asarray(es.ask())
                f = self.objective(mission, population, yaws)
                es.tell(list(population), f.tolist())
                k = int(np.argmin(f))
                if f[k] < best_f:
                    best_x, best_f = population[k].copy(), float(f[k])
                generations += 1
                generation_s = self.clock() - t_gen
        self.last_generations = generations
        self.last_fallback = False
        if best_f < cfg.infeasible_penalty:
            seq = Sequences(best_x[None, :], mission, yaws)
            x, y, z = (float(v) for v in seq.positions[0, 0])
            first = Pose(x, y, z, float(seq.yaws[0, 0]))
            if self._first_is_feasible(mission, first, float(seq.cost[0, 0])):
                self._warm = best_x.reshape(horizon, _DIMS_PER_HOP)
                self._warm_target = first
                return first
        self.last_fallback = True
        self._warm, self._warm_target = None, None
        return int(np.argmax(self._fallback.scores(mission)))

    def objective(self, mission: Mission, x: np.ndarray, yaws: np.ndarray) -> np.ndarray:
        """Objective to minimise for a population ``x`` (``P x 4H``): ``-J`` or a penalty."""
        cfg = self.config
        seq = Sequences(x, mission, yaws)
        n_pop, horizon = seq.length.shape
        outside = np.any((seq.positions < 0.0) | (seq.positions > 1.0), axis=-1)
        blocked = np.zeros_like(outside)
        belief = mission.belief.labels
        margin = mission.config.graph.margin_voxels
        first_margin = self._first_margin(mission)
        buf = self._buf if self._buf is not None else traversal_buffer(belief.shape[0])
        start = mission.pose.position
        for p in range(n_pop):
            prev = start
            for h in range(horizon):
                here = seq.positions[p, h]
                if outside[p, h] or not segment_clear_with_margin(
                    belief, prev, here, FREE, UNKNOWN, margin if h else first_margin, buf
                ):
                    blocked[p, h:] = True
                    break
                prev = here
        over = seq.total_cost > mission.remaining_budget + _TINY
        violations = outside.sum(axis=1) + blocked.sum(axis=1) + seq.stays.sum(axis=1) + over
        utility = self.sequence_utility(mission.gp, seq.actions)
        score = utility / np.maximum(seq.total_cost, cfg.min_cost)
        return np.where(violations > 0, cfg.infeasible_penalty + violations, -score)

    # -- helpers -------------------------------------------------------------------------
    def sequence_utility(self, gp: IncrementalGP, actions: np.ndarray) -> np.ndarray:
        """Sum over each sequence of UCB with sequentially fantasised variance (``P``)."""
        n_pop, horizon, _ = actions.shape
        flat = actions.reshape(-1, 4)
        mean, _ = gp.predict(flat)
        gcfg = gp.config
        emb = embed_actions(flat, gcfg.yaw_scale).reshape(n_pop, horizon, -1)
        gaps = np.linalg.norm(emb[:, :, None, :] - emb[:, None, :, :], axis=-1)
        cov = matern(gaps / gcfg.length_scale, gcfg.nu, gcfg.prior_var)
        if gp.n:
            # the GP's whitened cross-covariance L^-1 K(X, A): posterior cov = K - W^T W
            w = gp.whitened(flat).reshape(gp.n, n_pop, horizon)
            cov = cov - np.einsum("npi,npj->pij", w, w)
        noisy = cov + (gcfg.noise_var + _JITTER) * np.eye(horizon)
        try:
            chol = np.linalg.cholesky(noisy)
            var = np.einsum("pii->pi", chol) ** 2 - gcfg.noise_var
        except np.linalg.LinAlgError:  # numerically indefinite: no fantasy discount
            var = np.einsum("pii->pi", cov)
        ucb = mean.reshape(n_pop, horizon) + self.config.beta * np.sqrt(np.maximum(var, 0.0))
        return ucb.sum(axis=1)

    def _horizon(self, mission: Mission) -> int:
        """The configured horizon, shortened to the hops the remaining budget allows."""
        shortest = mission.config.graph.radius_min
        if shortest <= 0:
            return self.config.horizon
        affordable = int(mission.remaining_budget // shortest)
        return max(1, min(self.config.horizon, affordable))

    def _starts(self, mission: Mission, horizon: int) -> np.ndarray:
        """Candidate initial means (``S x 4H``); the best one seeds the search.

        The last plan shifted by one hop (when the robot reached its first waypoint),
        and for each of the ``graph_starts`` best graph nodes by UCB per cost (the greedy
        choices, turns in place included) that node followed by a shuttle back and forth
        with a quarter turn per hop: always known-free when the node is reachable, so the
        search starts from a feasible sequence at least as good as the greedy step.
        """
        starts = []
        if (
            self._warm is not None
            and self._warm_target is not None
            and np.allclose(tuple(self._warm_target), tuple(mission.pose), atol=1e-9)
        ):
            hops = np.vstack([self._warm[1:], self._warm[-1:]])[:horizon]
            if hops.shape[0] < horizon:
                hops = np.vstack([hops, np.repeat(hops[-1:], horizon - hops.shape[0], axis=0)])
            starts.append(hops.reshape(-1))
        graph = mission.graph
        scores = self._fallback.scores(mission)
        order = np.argsort(-scores, kind="stable")
        for node in order[: self.config.graph_starts]:
            if not np.isfinite(scores[node]):
                break
            offset = graph.poses[node, :3] - mission.pose.position
            yaw = float(graph.poses[node, 3])
            hops = []
            for _ in range(horizon):
                hops.append(np.concatenate([offset, [yaw]]))
                offset, yaw = -offset, yaw + _QUARTER_TURN
            starts.append(np.concatenate(hops))
        if not starts:
            direction = self.rng.standard_normal(3)
            mid = 0.5 * (mission.config.graph.radius_min + mission.config.graph.radius_max)
            hop = np.concatenate(
                [mid * direction / max(np.linalg.norm(direction), _TINY), [mission.pose.yaw]]
            )
            starts.append(np.tile(hop, horizon))
        return np.array(starts, dtype=np.float64)

    def _first_margin(self, mission: Mission) -> int:
        """Clearance for the first hop: ``graph.margin_voxels``, or 0 when pinned.

        After arriving, the robot may see an obstacle right next to it; then no segment
        from its voxel keeps the margin and the graph offers only turns in place. The
        first hop then needs known-free voxels only (still collision-free) to get out.
        """
        margin = mission.config.graph.margin_voxels
        p = mission.pose.position
        buf = self._buf if self._buf is not None else traversal_buffer(mission.world.resolution)
        pinned = not segment_clear_with_margin(
            mission.belief.labels, p, p, FREE, UNKNOWN, margin, buf
        )
        return 0 if pinned else margin

    def _first_is_feasible(self, mission: Mission, pose: Pose, cost: float) -> bool:
        """The first waypoint is inside, known-free with margin and affordable."""
        p = pose.position
        if np.any(p < 0.0) or np.any(p > 1.0) or cost > mission.remaining_budget:
            return False
        buf = self._buf if self._buf is not None else traversal_buffer(mission.world.resolution)
        return bool(
            segment_clear_with_margin(
                mission.belief.labels,
                mission.pose.position,
                p,
                FREE,
                UNKNOWN,
                self._first_margin(mission),
                buf,
            )
        )

    def _randn(self, *shape: int) -> np.ndarray:
        """Standard normal samples for cma, from the planner's own generator."""
        return self.rng.standard_normal(shape)


def _blas_controller() -> Any:
    """A ``threadpoolctl`` controller when that package is installed, else ``None``.

    Every generation makes a few tiny triangular solves; a multi-threaded BLAS spends far
    more on waking its threads than on the arithmetic (and on a loaded machine a solve of
    a 20 x 20 system can take milliseconds), so the search runs with one BLAS thread.
    """
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - optional speed-up
        return None
    return ThreadpoolController()


def _snap(raw: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """Each angle in ``raw`` replaced by the circularly nearest yaw of ``yaws``."""
    diff = np.abs(np.angle(np.exp(1j * (raw[..., None] - yaws))))
    return yaws[np.argmin(diff, axis=-1)]
