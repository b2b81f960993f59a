"""The search planners ``rig-tree`` and ``mcts``: safety, budget, determinism, timing, skill.

Timing is tested on a fake clock that advances only when a search iteration ends, so the
number of iterations ``step_time`` allows is exact whatever the machine's load (the
real-time smoke check is part of the planner contract).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from ipp3d.errors import ConfigError
from ipp3d.evaluation.runner import run_mission
from ipp3d.graph.dynamic_graph import action_cost
from ipp3d.mission import Mission, MissionConfig
from ipp3d.planners import make_planner
from ipp3d.planners.base import AnytimePlanner, Decision
from ipp3d.planners.mcts import MCTSConfig, MCTSPlanner
from ipp3d.planners.rig_tree import (
    BranchGP,
    RIGTreeConfig,
    RIGTreePlanner,
    information_gain,
    known_clearance,
)
from ipp3d.world import Pose, World
from ipp3d.world.traversal import segment_clear_with_margin, traversal_buffer
from ipp3d.world.voxels import FREE, UNKNOWN

SEARCH_PLANNERS = ("rig-tree", "mcts")
SMALL_BUDGET = 1.5
ITERATION_S = 0.125
"""Fake seconds each search iteration takes (a power of two: the sums are exact)."""
FAKE_STEP_TIME = 1.0
"""``step_time`` on the fake clock: exactly ``FAKE_ITERATIONS`` iterations fit."""
FAKE_ITERATIONS = 8
ITERATION_METHOD = {"rig-tree": "_iterate", "mcts": "_simulate"}
"""The method running one search iteration of each planner."""
FIXED_ITERATIONS = {"max_iterations": 25, "step_time": 30.0}
"""An iteration limit with ample time: the amount of search is fixed."""
SKILL_BUDGET = 2.0
SKILL_SEEDS = range(4)


@pytest.fixture(params=SEARCH_PLANNERS)
def name(request: pytest.FixtureRequest) -> str:
    return request.param


class FakeClock:
    """A clock that only moves when told to, or by ``tick`` seconds per read."""

    def __init__(self, tick: float = 0.0) -> None:
        self.now = 0.0
        self.tick = tick

    def __call__(self) -> float:
        t = self.now
        self.now += self.tick
        return t

    def advance(self, seconds: float) -> None:
        self.now += seconds


def _time_iterations(planner: AnytimePlanner, method: str, seconds: float) -> FakeClock:
    """Put ``planner`` on a fake clock that advances ``seconds`` per call of ``method``."""
    clock = FakeClock()
    inner: Callable[..., Any] = getattr(planner, method)

    def timed(*args: Any, **kwargs: Any) -> Any:
        result = inner(*args, **kwargs)
        clock.advance(seconds)
        return result

    setattr(planner, method, timed)
    planner.clock = clock
    return clock


def _apply(mission: Mission, decision: Decision) -> None:
    if isinstance(decision, Pose):
        mission.fly_to(decision)
    else:
        mission.step(decision)


def _advanced_mission(world: World, steps: int) -> Mission:
    """A mission some greedy steps in, so the GP and the belief are not trivial."""
    mission = Mission(world, MissionConfig(), seed=3)
    greedy = make_planner("greedy")
    for _ in range(steps):
        mission.step(greedy.plan(mission))
    return mission


def test_branch_gp_matches_a_copied_gp(test_world: World) -> None:
    mission = _advanced_mission(test_world, 10)
    gp = mission.gp
    queries = mission.graph.poses[: 4 * 6]
    store = BranchGP(gp, mission.pose, capacity=16, max_depth=4)
    mean, var, *_ = store.evaluate(queries, np.zeros(queries.shape[0], dtype=np.int64))
    ref_mean, ref_var = gp.predict(queries)
    np.testing.assert_allclose(mean, ref_mean, atol=1e-12)
    np.testing.assert_allclose(var, ref_var, atol=1e-12)
    # a branch of three simulated observations at the predicted mean
    sim = gp.copy()
    parent = 0
    for k in (4, 9, 17):
        m, v, w, e, c = store.evaluate(queries[k : k + 1], np.array([parent]))
        parent = store.add(parent, queries[k], m[0], v[0], w[0], e[0], c[0])
        sim.add(queries[k : k + 1], sim.predict(queries[k : k + 1])[0])
    mean, var, *_ = store.evaluate(queries, np.full(queries.shape[0], parent))
    ref_mean, ref_var = sim.predict(queries)
    np.testing.assert_allclose(mean, ref_mean, atol=1e-12)
    np.testing.assert_allclose(var, ref_var, atol=1e-9)


def test_information_gain_ignores_known_views() -> None:
    gain = information_gain(np.array([0.5, 0.5, 0.0]), np.array([0.0, 1.0, 1.0]), 1.0, 1e-4, 0.02)
    assert gain[0] == 0.0
    assert gain[1] > gain[2] > 0.0


def test_known_clearance_needs_a_known_neighbourhood() -> None:
    labels = np.full((10, 10, 10), FREE, dtype=np.uint8)
    labels[5, 5, 6] = UNKNOWN
    points = (np.array([[5, 5, 5], [5, 5, 2], [0, 0, 0]]) + 0.5) / 10
    np.testing.assert_array_equal(known_clearance(labels, points, 1), [False, True, True])
    np.testing.assert_array_equal(known_clearance(labels, points, 0), [True, True, True])


@pytest.mark.parametrize(
    ("config", "field", "value"),
    [
        (RIGTreeConfig, "step_time", 0.0),
        (RIGTreeConfig, "max_iterations", -1),
        (RIGTreeConfig, "turn_probability", 1.5),
        (RIGTreeConfig, "selection", "best"),
        (MCTSConfig, "step_time", -1.0),
        (MCTSConfig, "widening_exponent", 2.0),
        (MCTSConfig, "sim_sample_tries", 1),
    ],
)
def test_config_is_validated(config: type, field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        config.from_dict({field: value})


def test_actions_are_legal_affordable_and_safe(name: str, test_world: World) -> None:
    mission = Mission(test_world, MissionConfig(budget=SMALL_BUDGET), seed=1)
    planner = make_planner(name, {"step_time": 0.02})
    planner.reset(mission, np.random.default_rng(1))
    buf = traversal_buffer(test_world.resolution)
    graph_cfg = mission.config.graph
    while not planner.finished(mission):
        decision = planner.plan(mission)
        if isinstance(decision, Pose):
            a, b = mission.pose.position, decision.position
            assert segment_clear_with_margin(
                mission.belief.labels, a, b, FREE, UNKNOWN, graph_cfg.margin_voxels, buf
            )
            cost = action_cost(mission.pose, decision, graph_cfg.yaw_cost)
            assert 0.0 < cost <= mission.remaining_budget
            assert any(abs(decision.yaw - y) < 1e-9 for y in graph_cfg.yaws)
            mission.fly_to(decision)
        else:
            assert mission.graph.legal[decision]
            mission.step(decision)
        assert mission.budget_used <= mission.budget
    assert mission.steps > 1
    assert mission.collisions == 0


def test_fixed_iterations_are_deterministic(name: str, test_world: World) -> None:
    config = MissionConfig(budget=SMALL_BUDGET)
    runs = [
        run_mission(test_world, make_planner(name, FIXED_ITERATIONS), config, seed=2)
        for _ in range(2)
    ]
    paths = [[(r["x"], r["y"], r["z"], r["yaw"]) for r in run.trajectory] for run in runs]
    assert paths[0] == paths[1]
    assert runs[0].mission.targets_found == runs[1].mission.targets_found


def test_step_time_fixes_the_iterations_on_a_fake_clock(name: str, test_world: World) -> None:
    mission = _advanced_mission(test_world, 8)
    timed = make_planner(name, {"step_time": FAKE_STEP_TIME})
    assert isinstance(timed, AnytimePlanner)
    _time_iterations(timed, ITERATION_METHOD[name], ITERATION_S)
    limited = make_planner(name, {"max_iterations": FAKE_ITERATIONS, "step_time": 30.0})
    timed.reset(mission, np.random.default_rng(0))
    limited.reset(mission, np.random.default_rng(0))
    for _ in range(3):
        decision = timed.plan(mission)
        # the deadline restarts with each decision; the set-up takes no fake time
        assert timed.last_iterations == FAKE_ITERATIONS  # type: ignore[attr-defined]
        # the clock decides only how far the search goes: the same search as a limit
        assert limited.plan(mission) == decision
        _apply(mission, decision)


def test_a_spent_step_time_stops_rig_tree_before_and_mcts_after_one_iteration(
    name: str, test_world: World
) -> None:
    mission = _advanced_mission(test_world, 8)
    # every read is a whole step_time after the previous one: the set-up spends it all
    clock = FakeClock(tick=FAKE_STEP_TIME)
    planner = make_planner(name, {"step_time": FAKE_STEP_TIME})
    assert isinstance(planner, AnytimePlanner)
    planner.clock = clock
    planner.reset(mission, np.random.default_rng(0))
    decision = planner.plan(mission)
    assert planner.last_iterations == {"rig-tree": 0, "mcts": 1}[name]  # type: ignore[attr-defined]
    # no tree: both fall back to a legal node of the dynamic graph
    assert isinstance(decision, int)
    assert mission.graph.legal[decision]


def test_clock_can_be_given_to_the_constructor() -> None:
    clock = FakeClock()
    for cls in (RIGTreePlanner, MCTSPlanner):
        planner = cls(clock=clock)
        assert planner.clock is clock
        assert cls().clock is time.perf_counter


def test_finds_at_least_as_many_targets_as_random(name: str, test_world: World) -> None:
    config = MissionConfig(budget=SKILL_BUDGET)

    def mean_found(planner_name: str, options: dict) -> float:
        found = [
            run_mission(
                test_world, make_planner(planner_name, options), config, seed=s
            ).mission.targets_found
            for s in SKILL_SEEDS
        ]
        return float(np.mean(found))

    assert mean_found(name, FIXED_ITERATIONS) >= mean_found("random", {})
