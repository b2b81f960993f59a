"""One contract every registered planner must satisfy (legal, within budget, safe, seeded).

A planner module registers itself; adding it to ``ipp3d.planners`` is enough to be tested
here. Search planners have ``step_time`` (seconds per decision) and ``max_iterations``
(0 = unlimited) config fields: the time test runs them on time alone, the determinism
test on an iteration limit with ample time, so the amount of search is fixed. Planners
that need inputs (a path file) get them from ``planner_options``; a planner that
documents collisions (it ignores obstacles) is listed in ``MAY_COLLIDE``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from ipp3d.evaluation.runner import run_mission
from ipp3d.mission import Mission, MissionConfig
from ipp3d.planners import available_planners, make_planner
from ipp3d.world import Pose, World

MAY_COLLIDE = {"waypoints"}
"""Planners that fly straight without avoiding obstacles."""
CONTRACT_BUDGET = 1.5
STEP_TIME_TOLERANCE_S = 0.25
"""Allowed overrun of a planner's ``step_time`` per decision (graph work, GC, load)."""


def planner_options(name: str, tmp_path: Path, timed: bool = True) -> dict:
    """Options a planner needs to run in the contract test (fast settings)."""
    if name == "waypoints":
        path = tmp_path / "path.json"
        path.write_text(json.dumps([[0.1, 0.1, 0.2, 0.0], [0.3, 0.2, 0.2, 1.5708]]))
        return {"path": str(path)}
    options: dict = {}
    cls_config = make_planner_config_fields(name)
    if "step_time" in cls_config:
        options["step_time"] = 0.02 if timed else 10.0
    if "max_iterations" in cls_config:
        options["max_iterations"] = 0 if timed else 30
    return options


def make_planner_config_fields(name: str) -> set[str]:
    from ipp3d.planners import planner_class

    return set(planner_class(name).config_class.__dataclass_fields__)


@pytest.fixture(params=available_planners())
def planner_name(request: pytest.FixtureRequest) -> str:
    return request.param


def test_planner_contract(planner_name: str, test_world: World, tmp_path: Path) -> None:
    config = MissionConfig(budget=CONTRACT_BUDGET)
    options = planner_options(planner_name, tmp_path)
    planner = make_planner(planner_name, options)
    step_time = getattr(planner.config, "step_time", None)
    if step_time is not None:
        # one untimed decision first: compiling JIT kernels is not a per-step cost
        warm = Mission(test_world, config, seed=1)
        planner.reset(warm, np.random.default_rng(1))
        planner.plan(warm)
    mission = Mission(test_world, config, seed=0)
    planner.reset(mission, np.random.default_rng(0))
    while not planner.finished(mission):
        t0 = time.perf_counter()
        decision = planner.plan(mission)
        elapsed = time.perf_counter() - t0
        if step_time is not None:
            assert elapsed <= step_time + STEP_TIME_TOLERANCE_S
        if isinstance(decision, Pose):
            assert all(0.0 <= v <= 1.0 for v in decision[:3])
            mission.fly_to(decision)
        else:
            assert mission.graph.legal[int(decision)], "planner chose an illegal node"
            mission.step(int(decision))
        assert mission.budget_used <= mission.budget + 1e-12
    assert mission.steps > 0
    if planner_name not in MAY_COLLIDE:
        assert mission.collisions == 0


def test_planner_is_deterministic(planner_name: str, test_world: World, tmp_path: Path) -> None:
    config = MissionConfig(budget=CONTRACT_BUDGET)
    options = planner_options(planner_name, tmp_path, timed=False)
    a = run_mission(test_world, make_planner(planner_name, options), config, seed=4)
    b = run_mission(test_world, make_planner(planner_name, options), config, seed=4)
    pa = [(r["x"], r["y"], r["z"], r["yaw"]) for r in a.trajectory]
    pb = [(r["x"], r["y"], r["z"], r["yaw"]) for r in b.trajectory]
    assert pa == pb
    assert a.summary()["targets_found"] == b.summary()["targets_found"]
