"""The gymnasium environment: API compliance, masks, the observation, and a bad
``scenario_file`` refused with the scenario's one-line error."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ipp3d.mission.gym_env  # noqa: F401  (registers the env)
import ipp3d.mission.gym_env as gym_env
from ipp3d.errors import ConfigError, ScenarioError
from ipp3d.mission import MissionConfig


def test_registered_and_passes_check_env() -> None:
    env = gym.make(gym_env.ENV_ID, config=MissionConfig(budget=1.0), budget_range=(1.0, 1.5))
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_masked_random_episode_ends_and_reports() -> None:
    env = gym_env.DynamicGraphIPPEnv(scenario="random", budget_range=(1.0, 1.0))
    obs, info = env.reset(seed=3)
    assert obs["nodes"].shape == (84, 9)
    rng = np.random.default_rng(0)
    total = 0.0
    for _ in range(300):
        legal = np.flatnonzero(obs["action_mask"])
        obs, reward, terminated, truncated, info = env.step(int(rng.choice(legal)))
        assert not info["illegal_action"]
        total += reward
        if terminated or truncated:
            break
    assert terminated
    assert info["budget_used"] <= 1.0 + 1e-12
    assert info["collisions"] == 0
    assert total > 0


def test_illegal_action_changes_nothing() -> None:
    env = gym_env.DynamicGraphIPPEnv(budget_range=(2.0, 2.0))
    obs, _ = env.reset(seed=0)
    illegal = int(np.flatnonzero(obs["action_mask"] == 0)[0])
    obs2, reward, _terminated, _truncated, info = env.step(illegal)
    assert info["illegal_action"]
    assert reward == 0.0
    np.testing.assert_array_equal(obs["nodes"], obs2["nodes"])


def test_reset_seed_reproducible() -> None:
    env = gym_env.DynamicGraphIPPEnv()
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=11)
    np.testing.assert_array_equal(a["nodes"], b["nodes"])


def test_the_training_env_is_the_gym_env_and_reports_the_reward_parts() -> None:
    from ipp3d.training.rollout import EpisodeConfig, TrainingEnvFactory

    mission = MissionConfig.from_dict({"graph": {"k": 4}})
    episodes = EpisodeConfig(budget_low=0.6, budget_high=0.8, max_steps=3)
    env = TrainingEnvFactory(mission, episodes).build()
    assert isinstance(env, gym_env.DynamicGraphIPPEnv)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=4)
    assert env.mission is not None  # what training reads the policy's extra inputs from
    assert 0.6 <= env.mission.budget <= 0.8
    reward_cfg = mission.reward
    for step in range(1, episodes.max_steps + 1):
        action = int(np.flatnonzero(obs["action_mask"])[0])
        obs, reward, terminated, truncated, info = env.step(action)
        parts = reward_cfg.alpha * info["reward_exploration"]
        parts += reward_cfg.delta * info["reward_targets"]
        assert reward == pytest.approx(parts)
        if terminated:
            break
        assert truncated == (step == episodes.max_steps)  # max_steps truncation


def test_a_single_family_draws_its_world_seed_first() -> None:
    """One family draws no family: a run's episodes are what they were before mixes."""
    from gymnasium.utils.seeding import np_random

    from ipp3d.seeding import SEED_BOUND, TRAINING_SEED0
    from ipp3d.world.families import make_scenario

    env = gym_env.DynamicGraphIPPEnv(scenario="grid", budget_range=(1.0, 1.0))
    env.reset(seed=21)
    rng, _ = np_random(21)
    expected = make_scenario("grid", int(rng.integers(TRAINING_SEED0, SEED_BOUND)))
    assert env.mission is not None
    assert env.mission.world.scenario == expected


def test_a_family_mix_draws_each_episode_family_from_the_reset_seed() -> None:
    env = gym_env.DynamicGraphIPPEnv(scenario="grid+random+clustered", budget_range=(1.0, 1.0))
    assert env.families == ("grid", "random", "clustered")
    names = []
    for seed in range(12):
        env.reset(seed=seed)
        assert env.mission is not None
        names.append(env.mission.world.scenario.name)
    families = {name.rsplit("-", 1)[0] for name in names}
    assert families == {"grid", "random", "clustered"}
    assert all(int(name.rsplit("-", 1)[1]) >= gym_env.TRAINING_SEED0 for name in names)
    again = gym_env.DynamicGraphIPPEnv(scenario="grid+random+clustered", budget_range=(1.0, 1.0))
    again.reset(seed=5)
    assert again.mission is not None
    assert again.mission.world.scenario.name == names[5]


@pytest.mark.parametrize("layout", ["grid+nowhere", "grid+grid", ""])
def test_a_bad_training_layout_is_a_config_error(layout: str) -> None:
    from ipp3d.errors import ConfigError
    from ipp3d.training.rollout import EpisodeConfig

    with pytest.raises(ConfigError, match="layout"):
        EpisodeConfig(layout=layout)


def test_a_mix_with_a_repeated_family_is_refused_by_the_env() -> None:
    from ipp3d.errors import ConfigError

    with pytest.raises(ConfigError, match="twice"):
        gym_env.DynamicGraphIPPEnv(scenario="random+random")
    with pytest.raises(ConfigError, match="unknown scenario"):
        gym_env.DynamicGraphIPPEnv(scenario="random+nowhere")


@pytest.mark.parametrize("view_feature", [False, True])
def test_the_observation_holds_all_that_ipp3ds_policy_reads(view_feature: bool) -> None:
    from ipp3d.policy.inputs import observe
    from ipp3d.training.rollout import policy_observation

    config = MissionConfig.from_dict({"graph": {"k": 6, "view_feature": view_feature}})
    env = gym_env.DynamicGraphIPPEnv(scenario="random", config=config, budget_range=(1.0, 1.0))
    obs, _ = env.reset(seed=8)
    rng = np.random.default_rng(1)
    for _ in range(6):
        assert env.observation_space.contains(obs)
        assert env.mission is not None
        seen, planned = policy_observation(obs), observe(env.mission)  # training, deployment
        np.testing.assert_array_equal(seen.nodes, planned.nodes)
        np.testing.assert_array_equal(seen.valid, planned.valid)
        np.testing.assert_array_equal(seen.legal, planned.legal)
        assert seen.current == planned.current == env.mission.graph.current
        assert np.float32(seen.mu_th) == np.float32(planned.mu_th)
        obs, _, terminated, truncated, _ = env.step(int(rng.choice(np.flatnonzero(seen.legal))))
        if terminated or truncated:
            break


def test_a_threshold_outside_the_observation_box_is_refused() -> None:
    from ipp3d.errors import ConfigError

    config = MissionConfig.from_dict({"reward": {"mu_th": 50.0}})
    with pytest.raises(ConfigError, match=r"reward\.mu_th must lie in \[-10, 10\], got 50"):
        gym_env.DynamicGraphIPPEnv(config=config)


# == a bad scenario file ===================================================================


def test_non_utf8_scenario_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_bytes(b'{"resolution": 50, "name": "\xff\xfe"}')
    with pytest.raises(ScenarioError, match="not UTF-8"):
        gym.make("ipp3d/DynamicGraphIPP-v0", scenario_file=str(bad))


def test_huge_integer_in_scenario_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"resolution": 50, "expected_targets": 1' + "0" * 400 + "}")
    with pytest.raises(ScenarioError):
        gym.make("ipp3d/DynamicGraphIPP-v0", scenario_file=str(bad))


def test_the_budget_window_shows_what_the_planner_is_shown() -> None:
    """With ``budget_horizon`` the env's node features are the planner's under
    ``rl.budget_horizon`` (training sees what flying sees), and differ from the whole
    budget's while more than the window remains."""
    from ipp3d.policy.inputs import observe
    from ipp3d.training.rollout import EpisodeConfig

    env = gym_env.DynamicGraphIPPEnv(scenario="random", budget_range=(6.0, 6.0), budget_horizon=2.0)
    whole = gym_env.DynamicGraphIPPEnv(scenario="random", budget_range=(6.0, 6.0))
    obs, _ = env.reset(seed=5)
    obs_whole, _ = whole.reset(seed=5)
    assert env.mission is not None
    np.testing.assert_array_equal(obs["nodes"], observe(env.mission, horizon=2.0).nodes)
    assert not np.array_equal(obs["nodes"], obs_whole["nodes"])
    np.testing.assert_array_equal(obs["action_mask"], obs_whole["action_mask"])
    with pytest.raises(ConfigError, match="budget_horizon"):
        gym_env.DynamicGraphIPPEnv(budget_horizon=0.0)
    with pytest.raises(ConfigError, match="budget_horizon"):
        EpisodeConfig(budget_horizon=-1.0)
