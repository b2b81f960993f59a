"""Clairvoyant reference: the budgeted tour that sees the most fruit, planned knowing it all.

The clairvoyant planner knows the true world, occupancy and every fruit's position, and
plans the whole mission once, on its first decision. It is the ceiling the other
planners are measured against (the ``oracle`` knows the trees but not the fruit).

1. **Candidate views**, dense in the reachable free space: one seeded, uniformly jittered
   position in every cell of a grid of ``grid_spacing`` (kept when it lies in free space
   of the *true* grid inflated by ``margin_voxels``), each with every yaw of the mission's
   graph, plus (``rings``) the ``oracle``'s rings of views around every tree.
2. **What each view sees**: the mission's own sensor (occlusion, range and field of view
   included) is shot from every candidate into the true world, giving the exact set of
   fruit each view sees. The views that see the most not yet discovered fruit form the
   search pool (``max_views``; first the ``per_fruit_views`` best views of every fruit,
   so none is left without a view, then the rest by count).
3. **Routing**: the pool's positions are joined by straight segments clear of the true
   grid inflated by ``margin_voxels`` (the oracle's flight grid and test,
   :func:`~ipp3d.graph.reachability.clear_pairs`); other pairs are routed through a
   roadmap of those positions (:class:`~ipp3d.graph.roadmap.Roadmap`). A leg costs what
   the mission charges (:mod:`ipp3d.graph.costs`: length plus ``graph.yaw_cost`` for a
   change of yaw; the routing waypoints of a leg carry its view's yaw, so a leg turns at
   most once).
4. **Value of a plan**: the fruit its flight actually sees. A plan is flown in
   simulation exactly as :meth:`~ipp3d.mission.Mission.fly_to` flies it: the photos fall
   where the mission's schedule puts them (:mod:`ipp3d.mission.schedule`: every
   ``obs_interval`` of travel, continuing from earlier legs, and on arrival with
   ``arrival_shot``), each looking along its leg's yaw, and a last leg the budget cannot
   pay for is flown as far as it can be. Fruit already discovered count as seen.
5. **Tour search** (a budgeted maximum-coverage tour): cost-benefit greedy insertion
   (the view with the most new fruit per extra tour cost goes where it adds least cost,
   until the budget is spent), then up to ``iterations`` rounds of local search (fewer when
   the plan already sees every fruit any candidate sees), each one move
   drawn from the planner's seeded stream: remove a random segment of the tour, or random
   views (up to ``ruin_fraction`` of it), or swap one view for the unvisited view that
   adds the most fruit; re-order the rest by 2-opt; re-insert greedily against the fruit
   the rest of the flight already sees. A move is kept when the simulated flight sees at
   least as much fruit as before. The tours of the ``oracle``'s rings valued by the true
   fruit (each of its improvement rounds) are candidates as well, and the last leg may be
   extended towards the best of ``tail_candidates`` views the budget cannot fully reach.
   The plan flown is the candidate whose simulated flight sees the most fruit.

The search is bounded by its iteration count and seeded (the planner's stream and
``seed``), never by time: the plan does not depend on the machine's load. Every decision
after the first replays the plan; if the mission is not where the plan put it (it never
should be), the planner stops following the plan and falls back to the safe ``greedy``
choice on the mission's graph (:attr:`ClairvoyantPlanner.deviated`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import ClassVar, NamedTuple

import numpy as np
from scipy import sparse

from ipp3d.config import require
from ipp3d.errors import IllegalActionError
from ipp3d.graph.costs import BUDGET_EPS, action_cost, turn_costs
from ipp3d.graph.reachability import clear_pairs
from ipp3d.graph.roadmap import Roadmap
from ipp3d.graph.tours import tour_cost, two_opt
from ipp3d.mission.mission import Mission
from ipp3d.mission.schedule import leg_offsets
from ipp3d.planners.base import Decision, Planner, PlannerConfig, register
from ipp3d.planners.oracle import OracleConfig, OraclePlanner
from ipp3d.planners.search import SEED_BITS, ucb_per_cost
from ipp3d.sensing.models import make_sensor
from ipp3d.sensing.rendered_config import PerceptionNoiseConfig
from ipp3d.world.pose import Pose, wrap_yaw
from ipp3d.world.voxels import FREE, voxel_index

FALLBACK_UCB_BETA = 1.0
"""UCB weight of the ``greedy`` score the planner falls back to off its plan."""
DEVIATION_TOL = 1e-9
"""The mission's pose may differ from the planned one by this much (float noise)."""


MAX_GRID_CELLS = 8000
"""Most cells of the candidate grid (20^3, the unit cube's at the default spacing); a
larger world gets coarser cells, so planning costs the same at any size."""


@dataclasses.dataclass(frozen=True)
class ClairvoyantConfig(PlannerConfig):
    """Where the clairvoyant looks from and how long it searches for its tour."""

    grid_spacing: float = 0.05
    """Cell size of the grid of candidate positions (one seeded, jittered position per
    cell; 0.05 gives 8,000 cells, about 90 % of them free)."""
    rings: bool = True
    """Also use the ``oracle``'s rings of views around every tree as candidates (and the
    tours of those rings valued by the true fruit as candidate plans)."""
    standoffs: tuple[float, ...] = OracleConfig.standoffs
    """The rings' horizontal distances from the tree surface (``oracle.standoffs``)."""
    n_azimuths: int = OracleConfig.n_azimuths
    """Views per ring (``oracle.n_azimuths``)."""
    level_spacing: float = OracleConfig.level_spacing
    """Vertical spacing of the rings (``oracle.level_spacing``)."""
    top_clearance: float = OracleConfig.top_clearance
    """Height of the extra ring above each tree top (``oracle.top_clearance``)."""
    max_views: int = 1500
    """Candidate views kept for the tour search (those seeing the most new fruit)."""
    per_fruit_views: int = 3
    """The best views of every fruit that are kept whatever their rank."""
    margin_voxels: int = 1
    """Clearance from true occupied voxels along every flown segment."""
    edge_radius: float = 0.35
    """Longest roadmap edge used to route around blocked pairs."""
    roadmap_neighbours: int = 16
    """Roadmap edges per position (to its nearest clear neighbours)."""
    min_cost: float = 1e-3
    """Insertion costs are floored at this value when dividing new fruit by cost."""
    iterations: int = 1000
    """Local-search moves after the greedy tour (the search effort; 0: greedy only). The
    search stops earlier once the plan sees every fruit that any candidate view sees."""
    ruin_fraction: float = 0.25
    """Largest share of the tour's views a removal move takes out."""
    tail_candidates: int = 32
    """Views tried as the goal of a last, partly flown leg (0: none)."""
    seed: int = 0
    """Added to the planner's random stream (another seed, another search)."""

    LENGTHS: ClassVar[tuple[str, ...]] = (
        "grid_spacing",
        "standoffs",
        "level_spacing",
        "top_clearance",
        "edge_radius",
        "min_cost",
    )

    def __post_init__(self) -> None:
        require(
            math.isfinite(self.grid_spacing) and self.grid_spacing > 0,
            "grid_spacing must be a finite length > 0",
        )
        OracleConfig(  # the rings' geometry, checked as the oracle's own
            standoffs=self.standoffs,
            n_azimuths=self.n_azimuths,
            level_spacing=self.level_spacing,
            top_clearance=self.top_clearance,
        )
        require(self.max_views >= 1, "max_views must be >= 1")
        require(self.per_fruit_views >= 0, "per_fruit_views must be >= 0")
        require(self.margin_voxels >= 0, "margin_voxels must be >= 0")
        require(self.edge_radius > 0, "edge_radius must be > 0")
        require(self.roadmap_neighbours >= 1, "roadmap_neighbours must be >= 1")
        require(self.min_cost > 0, "min_cost must be > 0")
        require(self.iterations >= 0, "iterations must be >= 0")
        require(0 < self.ruin_fraction <= 1, "ruin_fraction must be in (0, 1]")
        require(self.tail_candidates >= 0, "tail_candidates must be >= 0")
        require(self.seed >= 0, "seed must be >= 0")


class Flight(NamedTuple):
    """A plan flown in simulation."""

    goals: list[Pose]
    """The poses to fly to, one per decision."""
    poses: list[Pose]
    """Where the mission ends each leg (a last leg cut short by the budget ends where the
    budget does)."""
    seen: np.ndarray
    """Bool per target: seen by the end of the flight (discovered before included)."""
    found: int
    """Targets seen by the end of the flight."""
    budget_used: float
    """The mission's ``budget_used`` at the end of the flight."""


class _Start(NamedTuple):
    """The mission's state when the plan is made."""

    pose: Pose
    residual: float
    budget_used: float
    budget: float
    steps: int
    seen: np.ndarray


class _Shots:
    """The targets the mission's sensor sees from a pose, cached by pose."""

    def __init__(self, mission: Mission) -> None:
        # the mission's own sensor model on the true world, without perception noise (the
        # clairvoyant knows the truth) and with a random stream of its own, so that
        # planning never draws from the mission's
        config = mission.config.sensor.replace(noise=PerceptionNoiseConfig())
        self.sensor = make_sensor(config, mission.world, np.random.default_rng(0))
        self.scratch = np.zeros_like(mission.world.labels)
        self.cache: dict[tuple[float, float, float, float], np.ndarray] = {}

    def seen(self, pose: Pose) -> np.ndarray:
        key = (pose.x, pose.y, pose.z, pose.yaw)
        hit = self.cache.get(key)
        if hit is None:
            hit = self.cache[key] = self.sensor.observe(pose, self.scratch).visible
        return hit


class _FruitRings(OraclePlanner):
    """The oracle's rings and tours, each view valued by the true fruit it sees."""

    def __init__(self, config: OracleConfig, shots: _Shots) -> None:
        super().__init__(config)
        self.shots = shots

    def _visibility(
        self, mission: Mission, views: np.ndarray
    ) -> tuple[sparse.csr_matrix, np.ndarray]:
        n_targets = mission.world.n_targets
        vis = _visibility_matrix(self.shots, views, n_targets).astype(np.float64)
        return vis, np.ones(n_targets)

    def ring_views(self, mission: Mission) -> np.ndarray:
        """The rings' view poses (``n x 4``), all in the oracle's flight grid."""
        flight = self._flight_grid(mission.world, mission.pose)
        return self._candidate_views(mission.world.scenario, flight)

    def tours(self, mission: Mission) -> list[list[Pose]]:
        """The flyable poses of the oracle's tour after each of its search iterations."""
        self.reset(mission, np.random.default_rng(0))
        self.begin_decision(mission)
        search = self._search
        assert search is not None
        nodes, roadmap = self._route
        out = []
        for _ in range(self.config.improve_rounds + 1):
            if not search.step():
                break
            out.append(self._expand(list(search.tour), nodes, roadmap))
        self._search = None
        return out


def _visibility_matrix(shots: _Shots, views: np.ndarray, n_targets: int) -> sparse.csr_matrix:
    """``views x targets`` bool: which targets each view (``n x 4``) sees."""
    rows, cols = [np.zeros(0, dtype=np.int64)], [np.zeros(0, dtype=np.int64)]
    for i, view in enumerate(views):
        seen = shots.seen(Pose(float(view[0]), float(view[1]), float(view[2]), float(view[3])))
        rows.append(np.full(seen.shape[0], i))
        cols.append(seen)
    r, c = np.concatenate(rows), np.concatenate(cols)
    return sparse.csr_matrix(
        (np.ones(r.shape[0], dtype=np.bool_), (r, c)), shape=(views.shape[0], n_targets)
    )


@register
class ClairvoyantPlanner(Planner):
    """Plans the budgeted tour seeing the most true fruit once, then flies it pose by pose."""

    name = "clairvoyant"
    config_class = ClairvoyantConfig
    config: ClairvoyantConfig

    def __init__(self, config: ClairvoyantConfig | None = None) -> None:
        super().__init__(config)
        self.flight: Flight | None = None
        """The plan, as flown in simulation (None until the first decision)."""
        self.deviated = False
        """The mission left the plan, or the plan is empty (no candidate view within the
        budget sees a fruit); the planner then flies the ``greedy`` fallback."""
        self.stats: dict[str, float] = {}
        """Sizes of the last plan's search (diagnostics)."""
        self._next = 0

    def reset(self, mission: Mission, rng: np.random.Generator) -> None:
        super().reset(mission, rng)
        self.flight = None
        self.deviated = False
        self.stats = {}
        self._next = 0

    def finished(self, mission: Mission) -> bool:
        if self.deviated:
            return mission.done
        if mission.truncated or mission.remaining_budget <= BUDGET_EPS:
            return True
        return self.flight is not None and self._next >= len(self.flight.goals)

    def plan(self, mission: Mission) -> Decision:
        if self.flight is None:
            self.flight = self._make_plan(mission)
            # an empty plan would end the mission where it starts; the fallback may still
            # find fruit, so it flies the mission off the plan instead
            self.deviated = not self.flight.goals
        elif not self.deviated and not self._on_plan(mission):
            self.deviated = True
        if self.deviated or self._next >= len(self.flight.goals):
            return self._fallback(mission)
        self._next += 1
        return self.flight.goals[self._next - 1]

    def _on_plan(self, mission: Mission) -> bool:
        """Whether the mission is where the plan put it after the last decision."""
        assert self.flight is not None
        expected = self.flight.poses[self._next - 1] if self._next else None
        if expected is None:
            return True
        return bool(np.allclose(mission.pose, expected, rtol=0.0, atol=DEVIATION_TOL))

    def _fallback(self, mission: Mission) -> Decision:
        """The safe ``greedy`` node of the mission's graph (known-free, within budget)."""
        if not mission.graph.legal.any():
            raise IllegalActionError("clairvoyant: no plan to follow and no legal action")
        return int(np.argmax(ucb_per_cost(mission, FALLBACK_UCB_BETA, self.config.min_cost)))

    # -- planning ------------------------------------------------------------------------
    def _make_plan(self, mission: Mission) -> Flight:
        """Search the tour (see the module docstring) and return its simulated flight."""
        cfg = self.config
        rng = np.random.default_rng((int(self.rng.integers(SEED_BITS)), cfg.seed))
        self._mission = mission
        self._shots = _Shots(mission)
        self._start = _Start(
            mission.pose,
            _residual(mission),
            mission.budget_used,
            mission.budget,
            mission.steps,
            mission.discovered.copy(),
        )
        rings = _FruitRings(
            OracleConfig(
                standoffs=cfg.standoffs,
                n_azimuths=cfg.n_azimuths,
                level_spacing=cfg.level_spacing,
                top_clearance=cfg.top_clearance,
                margin_voxels=cfg.margin_voxels,
                edge_radius=cfg.edge_radius,
                roadmap_neighbours=cfg.roadmap_neighbours,
                min_cost=cfg.min_cost,
            ),
            self._shots,
        )
        views = self._grid_views(mission, rings, rng)
        if cfg.rings:
            views = np.vstack([views, rings.ring_views(mission)])
        self._build_pool(mission, views)
        candidates: list[Flight] = []
        if self._cost.shape[0] > 1:
            candidates.append(self._search(rng))
            self.stats["search_found"] = float(candidates[0].found)
        if cfg.rings:
            candidates += [self.simulate(poses) for poses in rings.tours(mission)]
        if not candidates:
            return self.simulate([])
        best = max(candidates, key=lambda f: f.found)  # the first of equals: the search's
        best = self._extend_tail(best)
        self.stats.update(candidates=float(len(candidates)), found=float(best.found))
        return best

    def _grid_views(
        self, mission: Mission, rings: _FruitRings, rng: np.random.Generator
    ) -> np.ndarray:
        """One jittered position per grid cell in the flight grid's free space, every yaw."""
        workspace = mission.world.workspace
        extent = np.asarray(workspace.extent, dtype=np.float64)
        spacing = self.config.grid_spacing
        counts = np.ceil(extent / spacing - 1e-9)
        if counts.prod() > MAX_GRID_CELLS:  # a large world: coarser cells, the same count
            spacing *= float((counts.prod() / MAX_GRID_CELLS) ** (1.0 / 3.0))
            counts = np.ceil(extent / spacing - 1e-9)
        axes = [np.arange(int(c)) for c in counts]
        cells = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        points = np.minimum((cells + rng.random(cells.shape)) * spacing, extent)
        flight = rings._flight_grid(mission.world, mission.pose)
        self._flight = flight
        self._workspace = workspace
        idx = voxel_index(points, workspace)
        points = points[flight[idx[:, 0], idx[:, 1], idx[:, 2]] == FREE]
        yaws = np.asarray(mission.config.graph.yaws, dtype=np.float64)
        views = np.empty((points.shape[0], yaws.shape[0], 4))
        views[:, :, :3] = points[:, None, :]
        views[:, :, 3] = yaws
        return views.reshape(-1, 4)

    def _build_pool(self, mission: Mission, views: np.ndarray) -> None:
        """The search pool: the best views, their fruit, and the leg costs between them."""
        cfg = self.config
        n_targets = mission.world.n_targets
        vis = _visibility_matrix(self._shots, views, n_targets)
        new = ~self._start.seen
        count = np.asarray(vis[:, new].sum(axis=1)).ravel()
        order = np.lexsort((np.arange(count.shape[0]), -count))
        order = order[count[order] > 0]
        keep = np.zeros(views.shape[0], dtype=np.bool_)
        if cfg.per_fruit_views:
            by_fruit = vis[order].tocsc()
            for j in np.flatnonzero(new):
                rows = by_fruit.indices[by_fruit.indptr[j] : by_fruit.indptr[j + 1]]
                keep[order[np.sort(rows)[: cfg.per_fruit_views]]] = True
        chosen = [i for i in order if keep[i]][: cfg.max_views]
        chosen_set = set(chosen)
        chosen += [i for i in order if i not in chosen_set][: cfg.max_views - len(chosen)]
        pool = views[np.sort(np.asarray(chosen, dtype=np.int64))].reshape(-1, 4)
        start = np.asarray(self._start.pose, dtype=np.float64)
        nodes = np.vstack([start[None, :], pool])
        points, position = np.unique(nodes[:, :3], axis=0, return_inverse=True)
        position = position.ravel()
        # the start's position first: the roadmap joins point 0 to every point it sees
        first = int(position[0])
        swap = np.arange(points.shape[0])
        swap[[0, first]] = swap[[first, 0]]
        points = points[swap]
        inverse = np.argsort(swap)
        position = inverse[position]
        clear = clear_pairs(self._flight, points, margin=0, grid=self._workspace)  # margin in grid
        roadmap = Roadmap(points, clear, cfg.edge_radius, cfg.roadmap_neighbours)
        yaw = nodes[:, 3]
        cost = roadmap.dist[position[:, None], position[None, :]]
        cost = cost + turn_costs(yaw[:, None], yaw[None, :], mission.config.graph.yaw_cost)
        reachable = np.isfinite(cost[0])
        reachable[0] = True
        self._nodes, self._position, self._points, self._roadmap = (
            nodes[reachable],
            position[reachable],
            points,
            roadmap,
        )
        self._cost = cost[np.ix_(reachable, reachable)]
        rows = vis[np.sort(np.asarray(chosen, dtype=np.int64))][reachable[1:]]
        self._vis = sparse.vstack([sparse.csr_matrix((1, n_targets), dtype=np.bool_), rows])
        self._vis = self._vis.tocsr()
        self._vis_f = self._vis.astype(np.float64)
        self._limit = mission.remaining_budget - BUDGET_EPS
        seeable = self._start.seen.copy()
        seeable[self._vis.indices] = True
        self._seeable = int(np.count_nonzero(seeable))
        self.stats.update(
            views=float(views.shape[0]),
            pool=float(self._nodes.shape[0] - 1),
            positions=float(points.shape[0]),
        )

    # -- the tour search -----------------------------------------------------------------
    def _search(self, rng: np.random.Generator) -> Flight:
        """Greedy insertion, then ``iterations`` local-search moves (exact acceptance)."""
        tour = self._fill([0], self._start.seen.copy())
        flight = self.simulate(self.expand(tour))
        self.stats["iterations"] = 0.0
        for k in range(self.config.iterations):
            if flight.found >= self._seeable:  # every fruit any view sees: nothing to gain
                break
            self.stats["iterations"] = float(k + 1)
            candidate = self._move(tour, rng)
            if candidate is None:
                continue
            trial = self.simulate(self.expand(candidate))
            if trial.found >= flight.found:
                tour, flight = candidate, trial
        return flight

    def _move(self, tour: list[int], rng: np.random.Generator) -> list[int] | None:
        """One local-search move: ruin part of ``tour``, re-order, re-insert (or None)."""
        n = len(tour) - 1
        if n == 0:
            return None
        largest = max(1, int(self.config.ruin_fraction * n))
        kind = int(rng.integers(3))
        size = int(rng.integers(1, largest + 1))
        if kind == 0:  # a segment
            first = int(rng.integers(1, n - size + 2))
            rest = tour[:first] + tour[first + size :]
        elif kind == 1:  # random views
            drop = set((1 + rng.choice(n, size=size, replace=False)).tolist())
            rest = [v for k, v in enumerate(tour) if k not in drop]
        else:  # swap one view for the unvisited view adding the most fruit
            k = int(rng.integers(1, n + 1))
            rest = tour[:k] + tour[k + 1 :]
        rest = two_opt(rest, self._cost)
        seen = self.simulate(self.expand(rest)).seen
        if kind == 2:
            rest = self._insert_best(rest, seen, exclude=tour[k])
        return self._fill(rest, seen)

    def _insertion(self, tour: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Cheapest insertion position (after index) and extra cost of every node."""
        cost = self._cost
        t = np.asarray(tour)
        at_end = cost[t[-1]]
        if len(t) > 1:
            between = cost[t[:-1]] + cost[t[1:]] - cost[t[:-1], t[1:]][:, None]
            insert = np.vstack([between, at_end[None, :]])
        else:
            insert = at_end[None, :]
        where = np.argmin(insert, axis=0)
        return where, insert[where, np.arange(cost.shape[0])]

    def _insert_best(self, tour: list[int], seen: np.ndarray, exclude: int) -> list[int]:
        """Insert the affordable node with the most new fruit (not ``exclude``)."""
        gain = self._vis_f @ (~seen).astype(np.float64)
        where, extra = self._insertion(tour)
        length = tour_cost(tour, self._cost)
        ok = (gain > 0) & np.isfinite(extra) & (length + extra <= self._limit)
        ok[tour] = False
        ok[exclude] = False
        if not ok.any():
            return tour
        v = int(np.argmax(np.where(ok, gain, -np.inf)))
        seen |= self._row(v)
        return [*tour[: int(where[v]) + 1], v, *tour[int(where[v]) + 1 :]]

    def _fill(self, tour: list[int], seen: np.ndarray) -> list[int]:
        """Cost-benefit greedy insertion against ``seen`` while the budget allows."""
        tour = list(tour)
        seen = seen.copy()
        in_tour = np.zeros(self._cost.shape[0], dtype=np.bool_)
        in_tour[tour] = True
        length = tour_cost(tour, self._cost)
        while True:
            gain = self._vis_f @ (~seen).astype(np.float64)
            where, extra = self._insertion(tour)
            ok = ~in_tour & (gain > 0) & np.isfinite(extra) & (length + extra <= self._limit)
            if not ok.any():
                return tour
            ratio = np.where(ok, gain / np.maximum(extra, self.config.min_cost), -np.inf)
            v = int(np.argmax(ratio))
            tour.insert(int(where[v]) + 1, v)
            in_tour[v] = True
            length += float(extra[v])
            seen |= self._row(v)

    def _row(self, v: int) -> np.ndarray:
        """Bool per target: seen from node ``v``."""
        row = np.zeros(self._vis.shape[1], dtype=np.bool_)
        row[self._vis.indices[self._vis.indptr[v] : self._vis.indptr[v + 1]]] = True
        return row

    def _extend_tail(self, flight: Flight) -> Flight:
        """Try a last leg towards views the rest of the budget cannot fully reach."""
        n_try = self.config.tail_candidates
        if n_try == 0 or not flight.poses or self._cost.shape[0] <= 1:
            return flight
        start = self._start
        if flight.budget_used >= start.budget - BUDGET_EPS:
            return flight
        if start.steps + len(flight.poses) >= self._mission.config.max_steps:
            return flight
        gain = self._vis_f @ (~flight.seen).astype(np.float64)
        order = np.lexsort((np.arange(gain.shape[0]), -gain))
        order = order[gain[order] > 0][:n_try]
        end = flight.poses[-1]
        end_point = np.array([end.x, end.y, end.z])
        best = flight
        for v in order:
            route = self._route_to(end_point, int(v))
            if route is None:
                continue
            trial = self.simulate([*flight.goals, *route])
            if trial.found > best.found:
                best = trial
        return best

    def _route_to(self, point: np.ndarray, v: int) -> list[Pose] | None:
        """Poses flying from roadmap ``point`` to node ``v`` (None off the roadmap)."""
        match = np.flatnonzero(np.all(self._points == point, axis=1))
        if match.shape[0] == 0:
            return None
        route = self._roadmap.route(int(match[0]), int(self._position[v]))
        if not route:
            return None
        return [self._waypoint(k, v) for k in route]

    # -- plans as flights ----------------------------------------------------------------
    def expand(self, tour: list[int]) -> list[Pose]:
        """The poses flying ``tour`` (node indices from the start, node 0): each leg routed
        over the roadmap, its waypoints carrying the yaw of the view it leads to."""
        poses: list[Pose] = []
        for a, b in itertools.pairwise(tour):
            route = self._roadmap.route(int(self._position[a]), int(self._position[b]))
            if not route:  # unreachable: never chosen, its cost is infinite
                break
            poses += [self._waypoint(k, b) for k in route]
        return poses

    def _waypoint(self, k: int, v: int) -> Pose:
        """Roadmap point ``k`` with the yaw of node ``v`` (the view the leg leads to)."""
        x, y, z = (float(c) for c in self._points[k])
        return Pose(x, y, z, float(self._nodes[v, 3]))

    def simulate(self, poses: list[Pose]) -> Flight:
        """Fly ``poses`` from the plan's start as :meth:`Mission.fly_to` would: the same
        costs, the same photos (schedule and sensor), the same stop at the budget."""
        mission = self._mission
        cfg = mission.config
        start = self._start
        pose, residual, used, steps = start.pose, start.residual, start.budget_used, start.steps
        budget = start.budget
        seen = start.seen.copy()
        goals: list[Pose] = []
        flown: list[Pose] = []
        for goal in poses:
            if steps >= cfg.max_steps or max(budget - used, 0.0) <= BUDGET_EPS:
                break
            target, cost = _leg_end(pose, goal, max(budget - used, 0.0), cfg.graph.yaw_cost)
            a, b = pose.position, target.position
            length = float(np.linalg.norm(b - a))
            offsets, residual = leg_offsets(residual, length, cfg.obs_interval, cfg.arrival_shot)
            for s in offsets:
                p = a + (s / length) * (b - a)
                seen[self._shots.seen(Pose(float(p[0]), float(p[1]), float(p[2]), target.yaw))] = (
                    True
                )
            if cfg.arrival_shot:
                seen[self._shots.seen(target)] = True
            used = min(used + cost, budget)
            if budget - used < BUDGET_EPS:
                used = budget
            steps += 1
            pose = target
            goals.append(goal)
            flown.append(target)
        return Flight(goals, flown, seen, int(np.count_nonzero(seen)), used)


def _leg_end(pose: Pose, goal: Pose, remaining: float, yaw_cost: float) -> tuple[Pose, float]:
    """Where :meth:`Mission.fly_to` from ``pose`` towards ``goal`` ends, and what it costs,
    with ``remaining`` budget (the same arithmetic)."""
    target = Pose(goal.x, goal.y, goal.z, wrap_yaw(goal.yaw))
    cost = action_cost(pose, target, yaw_cost)
    if cost <= remaining:
        return target, cost
    turn = float(turn_costs(pose.yaw, target.yaw, yaw_cost))
    if turn > remaining:
        target = Pose(target.x, target.y, target.z, pose.yaw)
        turn = 0.0
    a, b = pose.position, target.position
    length = float(np.linalg.norm(b - a))
    frac = (remaining - turn) / length if length > 0 else 0.0
    p = a + min(frac, 1.0) * (b - a)
    return Pose(float(p[0]), float(p[1]), float(p[2]), target.yaw), remaining


def _residual(mission: Mission) -> float:
    """Travel since the mission's last scheduled photo, replayed from its flown path."""
    cfg = mission.config
    residual = 0.0
    for a, b in itertools.pairwise(mission.path):
        length = float(np.linalg.norm(b.position - a.position))
        _, residual = leg_offsets(residual, length, cfg.obs_interval, cfg.arrival_shot)
    return residual
