"""The exploration–exploitation reward: high-interest set, trace reduction, weights."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipp3d.belief import GPConfig, IncrementalGP
from ipp3d.errors import ConfigError
from ipp3d.mission import Mission, MissionConfig, RewardConfig
from ipp3d.mission.reward import combine, exploration_term, high_interest, workspace_actions
from ipp3d.world import World, grid_orchard

YAWS = (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)


def _dense_posterior(x_train, y_train, x_query, cfg: GPConfig):
    """Matérn-1/2 GP posterior by a direct dense solve (yaw embedded on a circle)."""

    def emb(a):
        a = np.asarray(a, float).reshape(-1, 4)
        s = cfg.yaw_scale
        return np.column_stack([a[:, :3], s * np.cos(a[:, 3]), s * np.sin(a[:, 3])])

    def k(a, b):
        r = np.linalg.norm(emb(a)[:, None] - emb(b)[None], axis=-1) / cfg.length_scale
        return cfg.prior_var * np.exp(-r)

    kxx = k(x_train, x_train) + cfg.noise_var * np.eye(len(x_train))
    kxq = k(x_train, x_query)
    mean = kxq.T @ np.linalg.solve(kxx, y_train)
    var = cfg.prior_var - np.sum(kxq * np.linalg.solve(kxx, kxq), axis=0)
    return mean, var


def test_high_interest_hand_computed():
    mean = np.array([0.1, 0.3, 0.5, 0.0, 0.39, -0.2])
    var = np.array([0.2, 0.05, 0.0, 0.4, 0.0, 0.7])
    # m + v = 0.3, 0.35, 0.5, 0.4, 0.39, 0.5
    mask = high_interest(mean, var, RewardConfig())
    np.testing.assert_array_equal(mask, [False, False, True, True, False, True])
    # beta scales the variance: m + 3 v = 0.7, 0.45, 0.5, 1.2, 0.39, 1.9
    mask = high_interest(mean, var, RewardConfig(beta=3.0))
    np.testing.assert_array_equal(mask, [True, True, True, True, False, True])
    # the threshold
    mask = high_interest(mean, var, RewardConfig(mu_th=0.45))
    np.testing.assert_array_equal(mask, [False, False, True, False, False, True])
    mask = high_interest(mean, var, RewardConfig(beta=0.0))
    np.testing.assert_array_equal(mask, [False, False, True, False, False, False])


def test_exploration_term_hand_computed():
    assert exploration_term(4.0, 3.0) == pytest.approx(0.25)
    assert exploration_term(2.0, 0.0) == pytest.approx(1.0)
    assert exploration_term(2.0, 2.0) == 0.0
    assert exploration_term(0.0, 0.0) == 0.0  # empty set
    assert exploration_term(0.0, 1.0) == 0.0


def test_combine_hand_computed():
    r = combine(4.0, 3.0, 5, 7, RewardConfig())
    assert r.exploration == pytest.approx(0.25)
    assert r.targets == 5
    assert r.total == pytest.approx(1.0 * 0.25 + 0.01 * 5)
    assert r.trace_before == 4.0
    assert r.trace_after == 3.0
    assert r.high_interest == 7
    r = combine(4.0, 3.0, 5, 7, RewardConfig(alpha=2.0, delta=0.5))
    assert r.total == pytest.approx(2.0 * 0.25 + 0.5 * 5)


def test_empty_high_interest_set_gives_zero_exploration():
    mean = np.zeros(5)
    var = np.full(5, 0.1)
    cfg = RewardConfig()
    in_set = high_interest(mean, var, cfg)
    assert not in_set.any()
    before = float(var[in_set].sum())
    r = combine(before, 0.0, 3, int(in_set.sum()), cfg)
    assert r.exploration == 0.0
    assert r.high_interest == 0
    assert r.total == pytest.approx(0.03)


def test_exploration_only_ablation_ignores_targets():
    cfg = RewardConfig(delta=0.0)
    for n_new in (0, 1, 40):
        r = combine(5.0, 4.0, n_new, 3, cfg)
        assert r.total == pytest.approx(0.2)
        assert r.targets == n_new  # still reported
    assert combine(5.0, 4.0, 40, 3, RewardConfig()).total == pytest.approx(0.2 + 0.4)


def test_reward_from_gp_state_matches_dense_computation():
    """r_e from a known GP state, before and after one step's observations."""
    cfg = GPConfig()
    rng = np.random.default_rng(3)
    seen_x = np.column_stack([rng.random((12, 3)), rng.choice(YAWS, size=12)])
    seen_y = rng.random(12) * 0.6
    # candidates at observed actions are certain: those with low utility leave the set
    candidates = np.vstack(
        [seen_x, np.column_stack([rng.random((28, 3)), rng.choice(YAWS, size=28)])]
    )
    new_x = np.column_stack([rng.random((3, 3)), rng.choice(YAWS, size=3)])
    new_y = rng.random(3) * 0.9

    gp = IncrementalGP(cfg)
    gp.add(seen_x, seen_y)
    mean_b, var_b = gp.predict(candidates)
    ref_mean_b, ref_var_b = _dense_posterior(seen_x, seen_y, candidates, cfg)
    np.testing.assert_allclose(mean_b, ref_mean_b, atol=1e-8)
    np.testing.assert_allclose(var_b, ref_var_b, atol=1e-8)

    rc = RewardConfig()
    in_set = high_interest(mean_b, var_b, rc)
    ref_set = ref_mean_b + 1.0 * ref_var_b >= 0.4
    np.testing.assert_array_equal(in_set, ref_set)
    assert 0 < in_set.sum() < len(candidates)

    gp.add(new_x, new_y)
    _, ref_var_a = _dense_posterior(
        np.vstack([seen_x, new_x]), np.concatenate([seen_y, new_y]), candidates, cfg
    )
    trace_before = float(ref_var_b[ref_set].sum())
    trace_after = float(ref_var_a[ref_set].sum())
    assert trace_after < trace_before
    reward = combine(
        float(var_b[in_set].sum()),
        float(gp.predict_var(candidates[in_set]).sum()),
        2,
        int(in_set.sum()),
        rc,
    )
    expected_re = (trace_before - trace_after) / trace_before
    assert 0 < expected_re < 1
    assert reward.exploration == pytest.approx(expected_re, rel=1e-6)
    assert reward.total == pytest.approx(expected_re + 0.02, rel=1e-6)
    assert reward.trace_before == pytest.approx(trace_before, rel=1e-9)
    assert reward.trace_after == pytest.approx(trace_after, rel=1e-6)
    assert reward.high_interest == int(ref_set.sum())


def test_workspace_actions_shape_and_coverage():
    acts = workspace_actions(4, YAWS)
    assert acts.shape == (4**3 * 4, 4)
    centres = (np.arange(4) + 0.5) / 4
    for axis in range(3):
        np.testing.assert_allclose(np.unique(acts[:, axis]), centres)
    np.testing.assert_allclose(np.unique(acts[:, 3]), YAWS)
    # every (position, yaw) pair exactly once
    assert len({tuple(np.round(a, 12)) for a in acts}) == len(acts)
    positions = {tuple(np.round(a[:3], 12)) for a in acts}
    assert len(positions) == 64
    # inside the cube, covering it evenly
    assert acts[:, :3].min() == pytest.approx(0.125)
    assert acts[:, :3].max() == pytest.approx(0.875)
    np.testing.assert_allclose(acts[:, :3].mean(axis=0), 0.5)

    eight = tuple(k * math.pi / 4 for k in range(8))
    acts8 = workspace_actions(3, eight)
    assert acts8.shape == (27 * 8, 4)
    assert len(np.unique(acts8[:, 3])) == 8
    assert workspace_actions(8, YAWS).shape == (2048, 4)


def test_reward_config_validation():
    with pytest.raises(ConfigError, match="alpha"):
        RewardConfig(alpha=-1.0)
    with pytest.raises(ConfigError, match="delta"):
        RewardConfig(delta=-0.1)
    with pytest.raises(ConfigError, match="workspace_grid"):
        RewardConfig(workspace_grid=1)
    with pytest.raises(ConfigError, match="trace_set"):
        RewardConfig.from_dict({"trace_set": "everywhere"})
    cfg = RewardConfig()
    assert (cfg.alpha, cfg.delta, cfg.beta, cfg.mu_th) == (1.0, 0.01, 1.0, 0.4)


# -- the reward inside a mission, recomputed from the outside ------------------------------


@pytest.mark.parametrize("trace_set", ["candidates", "workspace"])
def test_mission_reward_matches_recomputation(trace_set):
    config = MissionConfig.from_dict({"reward": {"trace_set": trace_set, "workspace_grid": 4}})
    mission = Mission(World(grid_orchard(0)), config, seed=1)
    rc = config.reward
    ws = workspace_actions(4, config.graph.yaws)
    rewards = []
    for _ in range(4):
        graph = mission.graph
        pool = graph.poses[graph.valid] if trace_set == "candidates" else ws
        gp_before = mission.gp.copy()
        mean_b, var_b = gp_before.predict(pool)
        found = mission.targets_found
        legal = np.flatnonzero(graph.legal)
        result = mission.step(int(legal[np.argmax(graph.cost[legal])]))
        in_set = high_interest(mean_b, var_b, rc)
        before = float(var_b[in_set].sum())
        after = float(mission.gp.predict_var(pool[in_set]).sum()) if in_set.any() else 0.0
        assert result.reward.high_interest == int(in_set.sum())
        assert result.reward.trace_before == pytest.approx(before, rel=1e-9, abs=1e-12)
        assert result.reward.trace_after == pytest.approx(after, rel=1e-6, abs=1e-9)
        assert result.reward.exploration == pytest.approx(exploration_term(before, after), abs=1e-9)
        assert result.reward.targets == mission.targets_found - found == result.new_targets
        assert result.reward.total == pytest.approx(
            rc.alpha * result.reward.exploration + rc.delta * result.new_targets
        )
        rewards.append(result.reward)
    assert any(r.exploration > 0 for r in rewards)
