"""rl's next-best-view bonus: the policy's log-probabilities plus unknown view per cost."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from ipp3d.errors import ConfigError
from ipp3d.evaluation.runner import run_mission
from ipp3d.graph.view import ViewVolume
from ipp3d.mission import Mission, MissionConfig
from ipp3d.planners import make_planner
from ipp3d.planners.rl import RLPlanner
from ipp3d.planners.search import MIN_COST
from ipp3d.policy.inputs import observe, policy_input
from ipp3d.shipped import PAPER_POLICY
from ipp3d.world import World


def _planner(**options: object) -> RLPlanner:
    """rl with ``options`` on the paper-faithful policy unless they name another model."""
    planner = make_planner("rl", {"model": PAPER_POLICY, **options})
    assert isinstance(planner, RLPlanner)
    return planner


def _state(test_world: World, steps: int = 0) -> Mission:
    """A mission (after ``steps`` of the plain policy) where the bonus changes the choice:
    the policy's most probable node, the best sums at weights 0.5 and 2 and the best view
    per cost are three different nodes (checked below)."""
    mission = Mission(test_world, MissionConfig(budget=4.0), seed=4)
    walker = _planner()
    walker.reset(mission, np.random.default_rng(0))
    for _ in range(steps):
        mission.step(walker.plan(mission))
    return mission


def _scores(planner: RLPlanner, mission: Mission) -> tuple[np.ndarray, np.ndarray]:
    """The policy's log-probabilities for a fresh state and each node's view per cost."""
    with torch.no_grad():
        out = planner.policy(policy_input(observe(mission), *planner.policy.initial_state()))
    log_probs = out.log_probs[0].numpy().astype(np.float64)
    g = mission.graph
    n = log_probs.shape[0]
    res = mission.belief.labels.shape[0]
    volume = ViewVolume(mission.config.sensor, res, mission.config.graph.yaws)
    view = np.zeros(n)
    for i in np.flatnonzero(g.valid[:n]):
        view[i] = volume.unknown_fraction(mission.belief.labels, g.poses[i : i + 1])[0]
    return log_probs, view / np.maximum(g.cost[:n], MIN_COST)


@pytest.mark.parametrize("weight", [0.5, 2.0])
def test_the_decision_is_the_best_sum_of_log_probability_and_view(
    test_world: World, weight: float
) -> None:
    mission = _state(test_world)
    planner = _planner(view_bonus=weight)
    planner.reset(mission, np.random.default_rng(0))
    log_probs, view = _scores(planner, mission)
    node = planner.plan(mission)
    assert mission.graph.legal[node]
    total = log_probs + weight * view
    assert total[node] == pytest.approx(total.max())
    assert node != int(np.argmax(log_probs))  # the bonus made the difference


def test_a_large_bonus_takes_the_view_and_zero_takes_the_policy(test_world: World) -> None:
    mission = _state(test_world)
    log_probs, view = _scores(_planner(), mission)
    legal = mission.graph.legal[: log_probs.shape[0]]
    assert view[legal].max() > view[legal].min()  # the state has something to choose

    plain = _planner()
    plain.reset(mission, np.random.default_rng(0))
    assert plain.plan(mission) == int(np.argmax(log_probs))

    greedy_view = _planner(view_bonus=1e6)
    greedy_view.reset(mission, np.random.default_rng(0))
    node = greedy_view.plan(mission)
    assert view[node] == pytest.approx(view[legal].max())
    assert view[int(np.argmax(log_probs))] < view[node]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"view_bonus": -1.0}, "view_bonus"),
        ({"view_bonus": math.nan}, "view_bonus"),
        ({"view_bonus": 1.0, "lookahead_samples": 4}, "cannot be combined"),
    ],
)
def test_view_bonus_options_are_validated(options: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        make_planner("rl", options)


def test_missions_with_the_bonus_stay_safe_and_reproducible(test_world: World) -> None:
    results = [
        run_mission(test_world, _planner(view_bonus=1.0), MissionConfig(budget=3.0), seed=5)
        for _ in range(2)
    ]
    m = results[0].mission
    assert m.collisions == 0
    assert m.budget_used <= m.budget + 1e-9
    assert [r["x"] for r in results[0].trajectory] == [r["x"] for r in results[1].trajectory]
    assert m.targets_found == results[1].mission.targets_found


def test_a_view_feature_policy_scores_with_the_missions_own_view(test_world: World) -> None:
    """With the view node feature the bonus reuses ``Mission.graph_view``: the decision is
    the same as with each node's view computed afresh."""
    planner = _planner(model="dynamic-k20-view-prior-finetune", view_bonus=2.0)
    config = planner.mission_config(MissionConfig(budget=4.0))
    mission = Mission(test_world, config, seed=4)
    planner.reset(mission, np.random.default_rng(0))
    assert mission.graph_view is not None
    log_probs, view = _scores(planner, mission)
    node = planner.plan(mission)
    total = log_probs + 2.0 * view * mission.takes_photo(mission.graph.poses[: view.shape[0]])
    assert total[node] == pytest.approx(total.max())
