"""A tiny masked pointer task for testing PPO in seconds (no mission, no world).

Each step shows ``n_nodes`` nodes with random features, some padded and some illegal;
the reward is the ``x`` feature of the chosen node, so the best policy points at the
legal node with the largest ``x``. An episode lasts ``episode_steps`` steps. A uniform
policy earns about 0.5 per step, the optimum about 0.8.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ipp3d.config import Config, require
from ipp3d.graph.features import N_NODE_FEATURES, NODE_FEATURES
from ipp3d.policy.inputs import Observation

_X = NODE_FEATURES.index("x")
_TOY_MU_TH = 0.4


@dataclasses.dataclass(frozen=True)
class ToyConfig(Config):
    """Size of the toy task."""

    n_nodes: int = 8
    """Padded node count L."""
    min_valid: int = 4
    """At least this many nodes are real."""
    episode_steps: int = 4
    """Steps per episode."""

    def __post_init__(self) -> None:
        require(2 <= self.min_valid <= self.n_nodes, "need 2 <= min_valid <= n_nodes")
        require(self.episode_steps >= 1, "episode_steps must be >= 1")

    def build(self) -> ToyEnv:
        """A new environment (the factory interface of the trainer)."""
        return ToyEnv(self)


class ToyEnv:
    """Pick the legal node with the largest ``x``; see the module docstring."""

    def __init__(self, config: ToyConfig | None = None) -> None:
        self.config = config or ToyConfig()
        self.rng = np.random.default_rng(0)
        self._obs: Observation | None = None
        self._t = 0
        self._total = 0.0

    def _draw(self) -> Observation:
        cfg = self.config
        n_valid = int(self.rng.integers(cfg.min_valid, cfg.n_nodes + 1))
        valid = np.zeros(cfg.n_nodes, dtype=np.bool_)
        valid[:n_valid] = True
        legal = valid & (self.rng.random(cfg.n_nodes) < 0.7)
        legal[0] = False  # node 0 is the current pose, as in the mission
        if not legal.any():
            legal[1] = True
        nodes = np.zeros((cfg.n_nodes, N_NODE_FEATURES), dtype=np.float32)
        nodes[:n_valid] = self.rng.random((n_valid, N_NODE_FEATURES), dtype=np.float32)
        return Observation(nodes, valid, legal, 0, _TOY_MU_TH)

    def reset(self, seed: np.random.SeedSequence) -> Observation:
        """Start an episode drawn from ``seed``."""
        self.rng = np.random.default_rng(seed)
        self._t = 0
        self._total = 0.0
        self._obs = self._draw()
        return self._obs

    def step(self, node: int) -> tuple[Observation, float, bool, dict[str, float]]:
        """Reward the chosen node's ``x``; illegal choices are a bug of the caller."""
        obs = self._obs
        assert obs is not None
        assert obs.legal[node], "illegal toy action"
        reward = float(obs.nodes[node, _X])
        self._t += 1
        self._total += reward
        self._obs = self._draw()
        done = self._t >= self.config.episode_steps
        info = {"discovered_pct": 100.0 * self._total / self._t}
        return self._obs, reward, done, info
