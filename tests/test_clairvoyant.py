"""The ``clairvoyant`` reference planner on small worlds: its plan is what the flight sees,
it is at least as good as every other planner, it is seeded (no clock), safe and within
budget."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import sparse

from ipp3d.errors import ConfigError
from ipp3d.evaluation.runner import run_mission
from ipp3d.mission import Mission, MissionConfig
from ipp3d.planners import make_planner
from ipp3d.planners.clairvoyant import ClairvoyantPlanner
from ipp3d.planners.oracle import OraclePlanner
from ipp3d.world import OrchardConfig, Pose, World, random_orchard

FAST = {"grid_spacing": 0.1, "iterations": 100}
"""A coarser candidate grid and a shorter search: seconds per plan on the small worlds."""
SMALL = OrchardConfig(n_trees=8, targets_range=(80, 80))
BUDGET = 2.0
SEARCH_STEP_TIME = 0.05


class FruitRings(OraclePlanner):
    """The oracle's rings of views, each valued by the true fruit it sees through the
    mission's camera (fruit weight 1): the oracle with its ``_visibility`` swapped."""

    def _visibility(self, mission: Mission, views: np.ndarray):
        scratch = np.zeros_like(mission.world.labels)
        rows, cols = [], []
        for i, view in enumerate(views):
            seen = mission.sensor.observe(Pose(*view), scratch).visible
            rows.append(np.full(seen.shape[0], i))
            cols.append(seen)
        r, c = np.concatenate(rows), np.concatenate(cols)
        n = mission.world.n_targets
        vis = sparse.csr_matrix((np.ones(r.shape[0]), (r, c)), shape=(views.shape[0], n))
        return vis, np.ones(n)


@pytest.fixture(scope="module", params=[7, 3])
def small_world(request: pytest.FixtureRequest) -> World:
    return World(random_orchard(request.param, SMALL))


def _fly(world: World, options: dict, budget: float = BUDGET, seed=0):
    planner = make_planner("clairvoyant", options)
    result = run_mission(world, planner, MissionConfig(budget=budget), seed=seed)
    assert isinstance(planner, ClairvoyantPlanner)
    return planner, result


def test_sees_what_it_planned_and_at_least_every_other_planner(small_world: World) -> None:
    planner, mine = _fly(small_world, FAST)
    m = mine.mission
    assert planner.flight is not None
    assert not planner.deviated
    assert planner.flight.found == m.targets_found  # the simulated flight is the flight
    assert np.array_equal(planner.flight.seen, m.discovered)
    assert m.path[1:] == planner.flight.poses
    assert m.budget_used == planner.flight.budget_used <= BUDGET
    assert m.collisions == 0
    config = MissionConfig(budget=BUDGET)
    search = {"step_time": SEARCH_STEP_TIME}
    others = {
        "oracle": make_planner("oracle"),
        "fruit-valued rings": FruitRings(),
        "greedy": make_planner("greedy"),
        "rl": make_planner("rl"),
        "rig-tree": make_planner("rig-tree", search),
        "mcts": make_planner("mcts", search),
        "cmaes": make_planner("cmaes", search),
    }
    found = {
        name: run_mission(small_world, p, config, seed=0).mission.targets_found
        for name, p in others.items()
    }
    assert all(m.targets_found >= n for n in found.values()), (m.targets_found, found)
    assert m.targets_found > found["oracle"]


def test_same_seed_same_flight_different_seed_other_search() -> None:
    small_world = World(random_orchard(7, SMALL))
    _, a = _fly(small_world, FAST, seed=5)
    _, b = _fly(small_world, FAST, seed=5)
    assert a.mission.path == b.mission.path
    assert a.mission.targets_found == b.mission.targets_found
    _, c = _fly(small_world, {**FAST, "seed": 1}, seed=5)
    assert c.mission.path != a.mission.path  # another jittered grid, another search


def test_more_search_never_sees_less_before_the_tail() -> None:
    world = World(random_orchard(7, SMALL))
    found = []
    for iterations in (0, 40, 160):
        planner = make_planner("clairvoyant", {**FAST, "iterations": iterations, "rings": False})
        mission = Mission(world, MissionConfig(budget=BUDGET), seed=0)
        planner.reset(mission, np.random.default_rng(0))
        planner.plan(mission)
        assert isinstance(planner, ClairvoyantPlanner)
        found.append(planner.stats["search_found"])
    assert found == sorted(found)
    assert found[-1] > found[0]


def test_leaving_the_plan_falls_back_to_safe_graph_actions(test_world: World) -> None:
    planner = make_planner("clairvoyant", {**FAST, "iterations": 0})
    mission = Mission(test_world, MissionConfig(budget=BUDGET), seed=0)
    planner.reset(mission, np.random.default_rng(0))
    assert isinstance(planner, ClairvoyantPlanner)
    decision = planner.plan(mission)
    assert isinstance(decision, Pose)
    mission.step(int(np.flatnonzero(mission.graph.legal)[0]))  # not where the plan goes
    while not planner.finished(mission):
        decision = planner.plan(mission)
        assert planner.deviated
        assert not isinstance(decision, Pose)
        assert mission.graph.legal[decision]
        mission.step(decision)
    assert mission.done
    assert mission.collisions == 0


@settings(
    max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    world_seed=st.integers(0, 40),
    budget=st.floats(0.05, 3.0),
    margin=st.integers(0, 2),
    seed=st.integers(0, 3),
)
def test_never_collides_never_overspends(
    world_seed: int, budget: float, margin: int, seed: int
) -> None:
    world = World(random_orchard(world_seed, OrchardConfig(n_trees=10, targets_range=(40, 60))))
    options = {
        "grid_spacing": 0.2,
        "iterations": 20,
        "max_views": 200,
        "margin_voxels": margin,
        "seed": seed,
    }
    planner, result = _fly(world, options, budget=budget)
    m = result.mission
    assert m.collisions == 0
    assert m.budget_used <= budget
    assert planner.flight is not None
    if not planner.flight.goals:  # nothing to fly in the plan: the fallback flew the mission
        assert planner.deviated
        assert m.targets_found >= planner.flight.found
        return
    assert planner.flight.found == m.targets_found
    assert not planner.deviated


def test_an_empty_plan_hands_the_mission_to_the_fallback() -> None:
    """Budget 0.25 on this world: no candidate view within reach sees a fruit, but the
    fallback's first step does (the case hypothesis found)."""
    world = World(random_orchard(1, OrchardConfig(n_trees=10, targets_range=(40, 60))))
    options = {"grid_spacing": 0.2, "iterations": 20, "max_views": 200, "seed": 1}
    planner, result = _fly(world, options, budget=0.25)
    assert planner.flight is not None
    assert not planner.flight.goals
    assert planner.deviated
    assert result.mission.collisions == 0
    assert result.mission.budget_used <= 0.25
    assert result.mission.targets_found > planner.flight.found


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"iterations": -1}, "iterations"),
        ({"grid_spacing": 0.0}, "grid_spacing"),
        ({"ruin_fraction": 1.5}, "ruin_fraction"),
        ({"max_views": 0}, "max_views"),
    ],
)
def test_bad_options_are_config_errors(options: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        make_planner("clairvoyant", options)
