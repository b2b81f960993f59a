"""Looking ahead with the policy: the fantasised GP and the sample-and-score decision."""

from __future__ import annotations

import numpy as np
import pytest

from ipp3d.belief.fantasy import information_gain
from ipp3d.belief.gp import GPConfig, IncrementalGP
from ipp3d.errors import ConfigError
from ipp3d.evaluation.runner import run_mission
from ipp3d.mission import Mission, MissionConfig
from ipp3d.planners import make_planner
from ipp3d.planners.rl import RLPlanner
from ipp3d.shipped import PAPER_POLICY
from ipp3d.world import World


def _actions(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack([rng.random((n, 3)), rng.choice([0.0, np.pi / 2, np.pi], n)])


@pytest.mark.parametrize("n_real", [0, 6])
def test_predict_after_equals_observing_the_branch_at_its_mean(n_real: int) -> None:
    rng = np.random.default_rng(n_real)
    gp = IncrementalGP(GPConfig())
    queries = _actions(rng, 15)
    if n_real:
        gp.add(_actions(rng, n_real), rng.random(n_real))
    branch = queries[[2, 9, 11]]
    mean0, _ = gp.predict(queries)
    mean, var = gp.predict_after(queries, branch)
    dense = gp.copy()
    dense.add(branch, gp.predict(branch)[0])
    mean_d, var_d = dense.predict(queries)
    np.testing.assert_allclose(mean, mean0, atol=1e-12)
    np.testing.assert_allclose(mean, mean_d, atol=1e-10)
    np.testing.assert_allclose(var, var_d, atol=1e-10)
    np.testing.assert_allclose(gp.predict_after(queries, branch[:0])[1], gp.predict(queries)[1])


def _planner(**options: object) -> RLPlanner:
    """rl with ``options`` on the paper-faithful policy unless they name another model."""
    planner = make_planner("rl", {"model": PAPER_POLICY, **options})
    assert isinstance(planner, RLPlanner)
    return planner


def test_one_step_lookahead_picks_the_most_informative_first_action(test_world: World) -> None:
    mission = Mission(test_world, MissionConfig(budget=3.0), seed=0)
    planner = _planner(lookahead_samples=6, lookahead_horizon=1, lookahead_per_cost=False)
    planner.reset(mission, np.random.default_rng(0))
    node = planner.plan(mission)
    assert planner.lookahead is not None
    scores = planner.lookahead.last_scores
    assert scores.shape == (6,)
    gp = mission.gp.config
    gain = information_gain(
        mission.graph_mean[node : node + 1],
        mission.graph_var[node : node + 1],
        gp.prior_var,
        gp.noise_var,
        planner.config.lookahead_info_weight,
    )[0]
    assert gain == pytest.approx(scores.max())
    assert mission.graph.legal[node]


def test_lookahead_leaves_the_mission_stream_alone_and_is_seeded(test_world: World) -> None:
    mission = Mission(test_world, MissionConfig(budget=2.0), seed=0)
    before = mission.rng.bit_generator.state
    planner = _planner(lookahead_samples=3, lookahead_horizon=3)
    planner.reset(mission, np.random.default_rng(0))
    planner.plan(mission)
    assert mission.rng.bit_generator.state == before
    options = {"lookahead_samples": 3, "lookahead_horizon": 3}
    config = MissionConfig(budget=1.5)
    a = run_mission(test_world, _planner(**options), config, seed=3)
    b = run_mission(test_world, _planner(**options), config, seed=3)
    assert [r["x"] for r in a.trajectory] == [r["x"] for r in b.trajectory]
    assert a.mission.collisions == 0


def test_lookahead_options_are_validated() -> None:
    with pytest.raises(ConfigError, match="lookahead_samples must be >= 1"):
        make_planner("rl", {"lookahead_samples": 0})
    with pytest.raises(ConfigError, match="lookahead_horizon must be >= 1"):
        make_planner("rl", {"lookahead_horizon": 0})


def test_the_simulated_exploration_reward_is_the_missions_own(test_world: World) -> None:
    """The GP's variance does not depend on what is observed, only where: the simulated r_e
    of a step that observes only on arrival is the reward the mission then pays."""
    from ipp3d.planners.lookahead import PolicyLookahead

    config = MissionConfig(budget=3.0, obs_interval=100.0)  # one photo per step: the arrival
    mission = Mission(test_world, config, seed=0)
    for _ in range(3):
        graph = mission.graph
        node = int(np.flatnonzero(graph.legal & (graph.cost > 0))[0])
        simulated = PolicyLookahead._reward(
            mission, graph, mission.graph_mean, mission.graph_var, [], graph.poses[node]
        )
        result = mission.step(node)
        assert simulated == pytest.approx(config.reward.alpha * result.reward.exploration)
        assert result.reward.exploration > 0


def test_return_scores_are_the_first_reward_plus_the_critic(test_world: World) -> None:
    mission = Mission(test_world, MissionConfig(budget=3.0), seed=0)
    options = {"lookahead_samples": 4, "lookahead_horizon": 1, "lookahead_score": "return"}
    planner = _planner(**options)
    planner.reset(mission, np.random.default_rng(0))
    node = planner.plan(mission)
    assert planner.lookahead is not None
    scores = planner.lookahead.last_scores
    assert scores.shape == (4,)
    assert np.all(np.isfinite(scores))
    reward = planner.lookahead._reward(
        mission, mission.graph, mission.graph_mean, mission.graph_var, [], mission.graph.poses[node]
    )
    # the critic's value of the state after the chosen action is part of its score
    assert scores.max() != pytest.approx(reward)
    assert mission.graph.legal[node]
    config = MissionConfig(budget=1.5)
    a = run_mission(test_world, _planner(**options), config, seed=3)
    b = run_mission(test_world, _planner(**options), config, seed=3)
    assert [r["x"] for r in a.trajectory] == [r["x"] for r in b.trajectory]
    assert a.mission.collisions == 0
