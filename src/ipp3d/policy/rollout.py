"""Episodes for training: environments, seeding and whole-episode rollouts.

An :class:`EpisodeEnv` is anything with ``reset(seed) -> Observation`` and
``step(node) -> (Observation, reward, done, info)``. :class:`MissionEnv` flies missions
on the training layout; :class:`ipp3d.policy.toy.ToyEnv` is a tiny task for tests.

Every random choice of episode ``i`` of a run comes from ``episode_seed(run_seed, i)``:
world, budget, graph sampling and the sampled actions. So a batch of episodes is the
same whichever worker runs it, and a resumed run continues exactly.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, Protocol

import numpy as np
import torch

from ipp3d.config import Config, require
from ipp3d.mission.config import MissionConfig
from ipp3d.mission.mission import Mission
from ipp3d.policy.inputs import Observation, observe
from ipp3d.policy.network import AttentionPolicy, PolicyInput
from ipp3d.seeding import EPISODE_STREAM, SEED_BOUND, TRAINING_SEED0, stream, torch_seed
from ipp3d.world.families import make_scenario
from ipp3d.world.world import World


def episode_seed(run_seed: int, episode: int) -> np.random.SeedSequence:
    """The seed sequence of episode ``episode`` of the run seeded ``run_seed``."""
    return stream(run_seed, EPISODE_STREAM, episode)


@dataclasses.dataclass(frozen=True)
class EpisodeConfig(Config):
    """How training episodes are drawn (SPEC section 7)."""

    layout: str = "grid"
    """World family of the training worlds: ``grid`` (5x5 array) or ``random``."""
    budget_low: float = 7.0
    """Lower end of the uniform episode budget."""
    budget_high: float = 9.0
    """Upper end of the uniform episode budget."""
    max_steps: int = 256
    """Episodes are truncated after this many actions."""

    def __post_init__(self) -> None:
        require(self.layout in ("grid", "random"), "layout must be 'grid' or 'random'")
        require(0 < self.budget_low <= self.budget_high, "need 0 < budget_low <= budget_high")
        require(self.max_steps >= 1, "max_steps must be >= 1")


class EpisodeEnv(Protocol):
    """The interface rollouts need."""

    def reset(self, seed: np.random.SeedSequence) -> Observation:
        """Start an episode whose every random choice comes from ``seed``."""
        ...

    def step(self, node: int) -> tuple[Observation, float, bool, dict[str, float]]:
        """Take ``node``; returns the next observation, reward, terminated and info."""
        ...


@dataclasses.dataclass(frozen=True)
class MissionEnvFactory:
    """Picklable recipe of :class:`MissionEnv` (sent to worker processes)."""

    mission: MissionConfig
    episode: EpisodeConfig

    def build(self) -> MissionEnv:
        """A new environment."""
        return MissionEnv(self.mission, self.episode)


class MissionEnv:
    """A training mission on a freshly generated world per episode."""

    def __init__(self, mission: MissionConfig, episode: EpisodeConfig) -> None:
        self.mission_config = mission.replace(max_steps=episode.max_steps)
        self.episode = episode
        self.mission: Mission | None = None
        self._parts: dict[str, float] = {}

    def world_seed(self, rng: np.random.Generator) -> int:
        """A training world seed, in ``[TRAINING_SEED0, SEED_BOUND)``: never an evaluation seed."""
        return int(rng.integers(TRAINING_SEED0, SEED_BOUND))

    def reset(self, seed: np.random.SeedSequence) -> Observation:
        world_ss, mission_ss = seed.spawn(2)
        rng = np.random.default_rng(world_ss)
        layout = self.episode.layout
        world_config = self.mission_config.world_config(layout)
        world = World(make_scenario(layout, self.world_seed(rng), world_config))
        budget = float(rng.uniform(self.episode.budget_low, self.episode.budget_high))
        self.mission = Mission(world, self.mission_config, seed=mission_ss, budget=budget)
        self._parts = {"exploration": 0.0, "targets": 0.0}
        return observe(self.mission)

    def step(self, node: int) -> tuple[Observation, float, bool, dict[str, float]]:
        m = self.mission
        assert m is not None
        result = m.step(node)
        self._parts["exploration"] += result.reward.exploration
        self._parts["targets"] += result.reward.targets
        info = {
            "discovered_pct": m.discovered_pct,
            "collisions": float(m.collisions),
            "truncated": float(m.truncated and not m.terminated),
            "reward_exploration": self._parts["exploration"],
            "reward_targets": self._parts["targets"],
        }
        return observe(m), float(result.reward.total), m.terminated, info


class Trajectory(NamedTuple):
    """One episode, step-major arrays of length T (the LSTM state is the one before)."""

    nodes: np.ndarray
    """``T x L x F`` float32."""
    valid: np.ndarray
    legal: np.ndarray
    current: np.ndarray
    mu_th: np.ndarray
    h: np.ndarray
    """``T x d`` float32 LSTM hidden state entering each step."""
    c: np.ndarray
    actions: np.ndarray
    log_probs: np.ndarray
    values: np.ndarray
    rewards: np.ndarray
    last_value: float
    """Bootstrap value after the last step: 0 if terminated, V(s_T) if truncated."""
    episode: int
    info: dict[str, float]
    """Final episode statistics (discovered %, reward parts, return, length)."""


def to_input(obs: Observation, h: torch.Tensor, c: torch.Tensor) -> PolicyInput:
    """A batch of one from a single observation."""
    return PolicyInput(
        torch.from_numpy(obs.nodes)[None],
        torch.from_numpy(obs.valid)[None],
        torch.from_numpy(obs.legal)[None],
        torch.tensor([obs.current]),
        torch.tensor([obs.mu_th], dtype=torch.float32),
        h,
        c,
    )


@torch.no_grad()
def run_episode(
    policy: AttentionPolicy, env: EpisodeEnv, run_seed: int, episode: int, max_steps: int
) -> Trajectory:
    """Play one whole episode, sampling actions from ``policy``."""
    ss = episode_seed(run_seed, episode)
    env_ss, action_ss = ss.spawn(2)
    gen = torch.Generator().manual_seed(torch_seed(action_ss))
    obs = env.reset(env_ss)
    h, c = policy.initial_state()
    rows: dict[str, list[Any]] = {k: [] for k in Trajectory._fields[:11]}
    info: dict[str, float] = {}
    done = False
    ret = 0.0
    while not done and len(rows["actions"]) < max_steps:
        x = to_input(obs, h, c)
        out = policy(x)
        action = int(torch.multinomial(out.log_probs[0].exp(), 1, generator=gen))
        for key, val in (
            ("nodes", obs.nodes),
            ("valid", obs.valid),
            ("legal", obs.legal),
            ("current", obs.current),
            ("mu_th", obs.mu_th),
            ("h", h[0].numpy()),
            ("c", c[0].numpy()),
            ("actions", action),
            ("log_probs", float(out.log_probs[0, action])),
            ("values", float(out.value[0])),
        ):
            rows[key].append(val)
        obs, reward, done, info = env.step(action)
        rows["rewards"].append(reward)
        ret += reward
        h, c = out.h, out.c
    last_value = 0.0
    if not done:  # truncated: bootstrap from the value of the state reached
        last_value = float(policy(to_input(obs, h, c)).value[0])
    info = {**info, "return": ret, "length": float(len(rows["actions"]))}
    arrays = {
        "nodes": np.stack(rows["nodes"]).astype(np.float32),
        "valid": np.stack(rows["valid"]),
        "legal": np.stack(rows["legal"]),
        "current": np.asarray(rows["current"], dtype=np.int64),
        "mu_th": np.asarray(rows["mu_th"], dtype=np.float32),
        "h": np.stack(rows["h"]).astype(np.float32),
        "c": np.stack(rows["c"]).astype(np.float32),
        "actions": np.asarray(rows["actions"], dtype=np.int64),
        "log_probs": np.asarray(rows["log_probs"], dtype=np.float32),
        "values": np.asarray(rows["values"], dtype=np.float32),
        "rewards": np.asarray(rows["rewards"], dtype=np.float32),
    }
    return Trajectory(**arrays, last_value=last_value, episode=episode, info=info)
