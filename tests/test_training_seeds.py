"""Training draws its worlds from seeds >= 1,000,000: never a seed kept for evaluation."""

from __future__ import annotations

import numpy as np

from ipp3d.mission import MissionConfig
from ipp3d.mission.gym_env import DynamicGraphIPPEnv
from ipp3d.policy.rollout import EpisodeConfig, MissionEnv
from ipp3d.seeding import SEED_BOUND, TRAINING_SEED0


def test_training_world_seeds_are_at_or_above_the_training_floor() -> None:
    env = MissionEnv(MissionConfig(), EpisodeConfig())
    rng = np.random.default_rng(0)
    seeds = np.array([env.world_seed(rng) for _ in range(20_000)])
    assert seeds.min() >= TRAINING_SEED0
    assert seeds.max() < SEED_BOUND


def test_the_gym_env_draws_its_worlds_from_the_training_range(monkeypatch) -> None:
    import ipp3d.mission.gym_env as gym_env

    drawn = []
    real = gym_env.make_scenario

    def recording(family, seed, config=None):
        drawn.append(seed)
        return real(family, seed, config)

    monkeypatch.setattr(gym_env, "make_scenario", recording)
    env = DynamicGraphIPPEnv(scenario="grid")
    for s in range(5):
        env.reset(seed=s)
    assert len(drawn) == 5
    assert all(TRAINING_SEED0 <= seed < SEED_BOUND for seed in drawn)
