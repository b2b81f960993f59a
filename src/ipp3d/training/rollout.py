"""Training episodes on the Gymnasium env: per-episode seeding and whole-episode rollouts.

Training flies the users' environment, :class:`~ipp3d.mission.gym_env.DynamicGraphIPPEnv`
(built by :class:`TrainingEnvFactory` from the run's mission and episode configs), and
reads the policy's :class:`Observation` from the env's observation alone
(:func:`policy_observation`): an outside agent on the same env sees all that ipp3d's
policy sees. An :class:`EnvFactory` builds the env; :class:`ipp3d.training.toy.ToyConfig`
is the factory of a tiny task for tests.

Every random choice of episode ``i`` of a run comes from ``episode_seed(run_seed, i)``:
the env's ``reset(seed=...)`` (world, budget, graph sampling) and the sampled actions. So
a batch of episodes is the same whichever worker runs it, and a resumed run continues
exactly.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple, Protocol

import gymnasium as gym
import numpy as np
import torch

from ipp3d.config import Config, require
from ipp3d.mission.config import MissionConfig
from ipp3d.mission.gym_env import DynamicGraphIPPEnv, scenario_families
from ipp3d.policy.inputs import Observation, policy_input, stack
from ipp3d.policy.network import AttentionPolicy
from ipp3d.seeding import EPISODE_STREAM, stream, torch_seed
from ipp3d.world.families import available_families

EnvObs = dict[str, np.ndarray]
"""An observation of a training env (a Gymnasium ``Dict`` observation)."""


def episode_seed(run_seed: int, episode: int) -> np.random.SeedSequence:
    """The seed sequence of episode ``episode`` of the run seeded ``run_seed``."""
    return stream(run_seed, EPISODE_STREAM, episode)


def reset_seed(seed: np.random.SeedSequence) -> int:
    """The integer ``reset(seed=...)`` takes, drawn from ``seed`` (non-negative)."""
    return torch_seed(seed)


@dataclasses.dataclass(frozen=True)
class EpisodeConfig(Config):
    """How training episodes are drawn (docs/design.md, Training)."""

    layout: str = "grid"
    """World family of the training worlds (``grid``, the 5x5 array of the paper, or any
    registered family such as ``random`` or ``clustered``), or several joined by ``+``
    (``grid+random``): each episode then draws its family uniformly from the reset seed."""
    budget_low: float = 7.0
    """Lower end of the uniform episode budget."""
    budget_high: float = 9.0
    """Upper end of the uniform episode budget."""
    max_steps: int = 256
    """Episodes are truncated after this many actions."""
    budget_horizon: float | None = None
    """Show the policy the budget through a window of this many metres, as the planner's
    ``rl.budget_horizon`` does when it flies (None: the whole budget, the paper)."""

    def __post_init__(self) -> None:
        families = scenario_families(self.layout)
        known = available_families()
        unknown = [f for f in families if f not in known]
        require(
            not unknown, f"layout: unknown world family {unknown} (available: {', '.join(known)})"
        )
        require(len(set(families)) == len(families), f"layout: {self.layout!r} repeats a family")
        require(0 < self.budget_low <= self.budget_high, "need 0 < budget_low <= budget_high")
        require(self.max_steps >= 1, "max_steps must be >= 1")
        require(
            self.budget_horizon is None
            or (math.isfinite(self.budget_horizon) and self.budget_horizon > 0),
            "budget_horizon must be null or a finite length > 0",
        )


def policy_observation(obs: EnvObs) -> Observation:
    """The policy's input in an observation of a training env: its ``nodes``, ``valid``,
    ``action_mask`` (the legal nodes), ``current`` and ``mu_th`` (the keys of
    :class:`~ipp3d.mission.gym_env.DynamicGraphIPPEnv`'s observation)."""
    return Observation(
        obs["nodes"],
        obs["valid"].astype(np.bool_),
        obs["action_mask"].astype(np.bool_),
        int(obs["current"]),
        float(obs["mu_th"][0]),
    )


class EnvFactory(Protocol):
    """A picklable recipe of training environments (sent to worker processes)."""

    def build(self) -> gym.Env:
        """A new Gymnasium environment whose ``Dict`` observation holds the keys
        :func:`policy_observation` reads."""
        ...


@dataclasses.dataclass(frozen=True)
class TrainingEnvFactory:
    """The Gym env on freshly generated training worlds: ``episode.layout`` worlds drawn
    from the reset seed (seeds >= ``TRAINING_SEED0``), budget uniform in
    ``[budget_low, budget_high]``, truncated after ``episode.max_steps`` actions."""

    mission: MissionConfig
    episode: EpisodeConfig

    def build(self) -> DynamicGraphIPPEnv:
        """A new environment."""
        ep = self.episode
        return DynamicGraphIPPEnv(
            scenario=ep.layout,
            config=self.mission.replace(max_steps=ep.max_steps),
            budget_range=(ep.budget_low, ep.budget_high),
            budget_horizon=ep.budget_horizon,
        )


class Trajectory(NamedTuple):
    """One episode, step-major arrays of length T (the LSTM state is the one before)."""

    obs: Observation
    """The policy's observations, stacked (``T x L x F`` nodes, ...)."""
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


_SUMMED_INFO = ("reward_exploration", "reward_targets")
"""Per-step ``info`` entries that the episode statistics sum over the episode."""
_FINAL_INFO = ("discovered_pct", "collisions")
"""``info`` entries that the episode statistics take from the last step."""


@torch.no_grad()
def run_episode(policy: AttentionPolicy, env: gym.Env, run_seed: int, episode: int) -> Trajectory:
    """Play one whole episode (until terminated or truncated), sampling from ``policy``."""
    env_ss, action_ss = episode_seed(run_seed, episode).spawn(2)
    gen = torch.Generator().manual_seed(torch_seed(action_ss))
    env_obs, info = env.reset(seed=reset_seed(env_ss))
    obs = policy_observation(env_obs)
    h, c = policy.initial_state()
    rows: dict[str, list[Any]] = {k: [] for k in ("obs", "h", "c", "actions", "log_probs")}
    values, rewards = [], []
    totals = dict.fromkeys(_SUMMED_INFO, 0.0)
    terminated = truncated = False
    while not (terminated or truncated):
        out = policy(policy_input(obs, h, c))
        action = int(torch.multinomial(out.log_probs[0].exp(), 1, generator=gen))
        rows["obs"].append(obs)
        rows["h"].append(h[0].numpy())
        rows["c"].append(c[0].numpy())
        rows["actions"].append(action)
        rows["log_probs"].append(float(out.log_probs[0, action]))
        values.append(float(out.value[0]))
        env_obs, reward, terminated, truncated, info = env.step(action)
        obs = policy_observation(env_obs)
        rewards.append(float(reward))
        for key in _SUMMED_INFO:
            totals[key] += float(info.get(key, 0.0))
        h, c = out.h, out.c
    last_value = 0.0
    if not terminated:  # truncated: bootstrap from the value of the state reached
        last_value = float(policy(policy_input(obs, h, c)).value[0])
    stats = {k: float(info[k]) for k in _FINAL_INFO if k in info}
    stats |= {
        **totals,
        "truncated": float(truncated and not terminated),
        "return": float(sum(rewards)),
        "length": float(len(rewards)),
    }
    return Trajectory(
        obs=stack(rows["obs"]),
        h=np.stack(rows["h"]).astype(np.float32),
        c=np.stack(rows["c"]).astype(np.float32),
        actions=np.asarray(rows["actions"], dtype=np.int64),
        log_probs=np.asarray(rows["log_probs"], dtype=np.float32),
        values=np.asarray(values, dtype=np.float32),
        rewards=np.asarray(rewards, dtype=np.float32),
        last_value=last_value,
        episode=episode,
        info=stats,
    )
