"""The learned dynamic-graph planner: the PPO-trained attention policy, used greedily.

By default it loads the policy shipped with the package
(``ipp3d/models/dynamic-k20/policy.safetensors``); ``model`` picks another shipped policy by
name (``ipp3d/models/NAME/``) and ``checkpoint`` any other weights (a ``policy.safetensors``
file or a training run's folder). torch is
imported when the planner is built, so importing :mod:`ipp3d.planners` stays fast.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np

from ipp3d.config import require
from ipp3d.errors import CheckpointError, ConfigError
from ipp3d.graph.view import ViewVolume
from ipp3d.mission.config import MissionConfig
from ipp3d.mission.mission import Mission
from ipp3d.planners.base import Decision, Planner, PlannerConfig, register
from ipp3d.planners.lookahead import PolicyLookahead
from ipp3d.planners.search import DEFAULT_INFO_WEIGHT, MIN_COST
from ipp3d.shipped import PAPER_POLICY, SHIPPED_POLICY, shipped_models, shipped_policy_path

if TYPE_CHECKING:
    from ipp3d.policy.network import PolicyInput


def resolve_checkpoint(checkpoint: str | None, model: str = SHIPPED_POLICY) -> Path:
    """The weights file for the ``checkpoint`` option, else the shipped policy ``model``."""
    if checkpoint is None:
        return shipped_policy_path(model)
    from ipp3d.policy.checkpoint import weights_file

    return weights_file(Path(checkpoint).expanduser())


_WARMUP_NODES = 8
"""Node count of the dummy graph run once at load time."""


@functools.lru_cache(maxsize=8)
def _load(path: str, mtime_ns: int) -> Any:
    """Load a policy once per process and run one dummy forward pass, so the one-off cost
    of torch's first call is not counted as replanning time of the first step."""
    import torch

    from ipp3d.graph.features import n_node_features
    from ipp3d.policy.checkpoint import load_policy
    from ipp3d.policy.inputs import Observation, policy_input

    policy = load_policy(Path(path))
    legal = np.ones(_WARMUP_NODES, dtype=np.bool_)
    nodes = np.zeros((_WARMUP_NODES, n_node_features(policy.config.view_feature)), dtype=np.float32)
    with torch.no_grad():
        policy(policy_input(Observation(nodes, legal, legal, 0, 0.0), *policy.initial_state()))
    return policy


@dataclasses.dataclass(frozen=True)
class RLConfig(PlannerConfig):
    """Which policy to load and how to run it."""

    model: str = SHIPPED_POLICY
    """Shipped policy to load by name (a folder of ``ipp3d/models``). The default is the
    view-prior fine-tuned policy; ``dynamic-k20`` is the paper-faithful one."""
    checkpoint: str | None = None
    """Policy weights (file or run folder) instead of a shipped ``model``."""
    threads: int = 1
    """torch threads for inference (one is fastest for a single small graph)."""
    lookahead_samples: int = 1
    """Paths rolled forward per decision with the policy over simulated graphs and GP
    (:mod:`ipp3d.planners.lookahead`); 1 takes the most probable action (the paper)."""
    lookahead_horizon: int = 4
    """Actions per rolled-forward path."""
    lookahead_info_weight: float = DEFAULT_INFO_WEIGHT
    """Weight of the variance reduction in a path's information score."""
    lookahead_per_cost: bool = True
    """Score paths by information per unit of budget spent (else by total information)."""
    lookahead_score: Literal["information", "return"] = "information"
    """What ranks the paths: their views' information, or the policy's own estimates (the
    simulated exploration rewards plus the critic's value where the path ends)."""
    view_bonus: float = 0.0
    """Weight of a next-best-view term added to the policy's log-probabilities: each node's
    unknown view fraction (:class:`~ipp3d.graph.view.ViewVolume`) per unit of its cost,
    0 for a move that takes no photo; the decision is the legal node of highest sum.
    0 takes the policy's most probable node alone (the paper)."""

    MODEL_BEFORE: ClassVar[str | None] = PAPER_POLICY
    """The default ``model`` before it changed, which a folder that did not record the
    model ran; None for a planner whose default model never changed."""

    @classmethod
    def recorded_options(cls, options: dict[str, Any], *, stored: bool = False) -> dict[str, Any]:
        """``options`` with the ``model`` they load when no ``checkpoint`` is given: rl's
        default model changed (:data:`MODEL_BEFORE`), so a folder records it; a recorded
        rl without one is from before and ran the paper's policy."""
        out = dict(options)
        if cls.MODEL_BEFORE is not None and out.get("checkpoint") is None and "model" not in out:
            out["model"] = cls.MODEL_BEFORE if stored else cls.model  # (the field's default)
        return out

    def __post_init__(self) -> None:
        require(self.threads >= 1, "threads must be >= 1")
        require(self.lookahead_samples >= 1, "lookahead_samples must be >= 1")
        require(self.lookahead_horizon >= 1, "lookahead_horizon must be >= 1")
        require(self.lookahead_info_weight >= 0, "lookahead_info_weight must be >= 0")
        require(
            math.isfinite(self.view_bonus) and self.view_bonus >= 0,
            "view_bonus must be a finite number >= 0",
        )
        require(
            self.view_bonus == 0 or self.lookahead_samples == 1,
            "view_bonus and lookahead_samples > 1 cannot be combined (set one of them only)",
        )


@register
class RLPlanner(Planner):
    """Greedy (most probable legal node) decisions of the attention policy; deterministic."""

    name = "rl"
    config_class = RLConfig
    config: RLConfig

    def __init__(self, config: RLConfig | None = None) -> None:
        super().__init__(config)
        import torch

        torch.set_num_threads(self.config.threads)
        from ipp3d.policy import inputs  # noqa: F401  (imported before planning)

        if self.config.checkpoint is None:
            known = shipped_models()
            if self.config.model not in known:
                raise ConfigError(
                    f"{self.name}.model: no shipped policy {self.config.model!r} "
                    f"(shipped: {', '.join(known)})"
                )
        path = resolve_checkpoint(self.config.checkpoint, self.config.model)
        if not path.is_file():
            raise CheckpointError(f"{path}: policy checkpoint not found")
        self.path = path
        self.policy = _load(str(path.resolve()), path.stat().st_mtime_ns)
        self._state = self.policy.initial_state()
        self._view: ViewVolume | None = None
        cfg = self.config
        self.lookahead = (
            PolicyLookahead(
                self.policy,
                cfg.lookahead_samples,
                cfg.lookahead_horizon,
                cfg.lookahead_info_weight,
                cfg.lookahead_per_cost,
                cfg.lookahead_score,
            )
            if cfg.lookahead_samples > 1
            else None
        )

    def mission_config(self, config: MissionConfig) -> MissionConfig:
        """``config`` with the node features the policy was trained on (``view_feature``)."""
        view = self.policy.config.view_feature
        if config.graph.view_feature == view:
            return config
        return dataclasses.replace(
            config, graph=dataclasses.replace(config.graph, view_feature=view)
        )

    def reset(self, mission: Mission, rng: np.random.Generator) -> None:
        super().reset(mission, rng)
        net = self.policy.config
        if net.view_feature != mission.config.graph.view_feature:
            have = "with" if mission.config.graph.view_feature else "without"
            need = "with" if net.view_feature else "without"
            raise ConfigError(
                f"{self.path}: the policy was trained {need} the unknown-view node feature; "
                f"the mission has graph nodes {have} it (set graph.view_feature="
                f"{str(net.view_feature).lower()})"
            )
        n_yaws = len(mission.config.graph.yaws)
        if net.tokens == "position" and net.n_yaws != n_yaws:
            raise ConfigError(
                f"{self.path}: a position-token policy for {net.n_yaws} yaws cannot plan on "
                f"a graph with {n_yaws} yaws (graph.yaws)"
            )
        self._state = self.policy.initial_state()
        if self.config.view_bonus > 0:
            # the mission's own view volume when its nodes carry the feature, else ours
            self._view = mission.view_volume
            if self._view is None:
                res = mission.belief.labels.shape[0]
                self._view = ViewVolume(mission.config.sensor, res, mission.config.graph.yaws)

    def plan(self, mission: Mission) -> Decision:
        import torch

        from ipp3d.policy.inputs import observe, policy_input

        x = policy_input(observe(mission), *self._state)
        with torch.no_grad():
            out = self.policy(x)
        self._state = (out.h, out.c)
        if self.lookahead is not None:
            return self.lookahead.decide(mission, out.log_probs, self._state, self.rng)
        if self._view is not None:
            return self._with_view_bonus(mission, out.log_probs[0].numpy())
        if self.policy.config.view_prior and not mission.config.arrival_shot:
            return self._without_photoless_prior(mission, x, out.log_probs[0].numpy())
        return int(torch.argmax(out.log_probs[0]))

    def _without_photoless_prior(
        self, mission: Mission, x: PolicyInput, log_probs: np.ndarray
    ) -> int:
        """The decision of a ``view_prior`` policy under the paper's photo schedule: the
        network adds the prior to every node, this takes it back from the moves that take
        no photo (they reveal nothing)."""
        from ipp3d.policy.network import view_prior

        prior = view_prior(x.nodes, self.policy.config.view_prior)[0].numpy()
        photo = mission.takes_photo(mission.graph.poses[: log_probs.shape[0]])
        return int(np.argmax(np.where(photo, log_probs, log_probs - prior)))

    def _with_view_bonus(self, mission: Mission, log_probs: np.ndarray) -> int:
        """The legal node of highest log-probability plus ``view_bonus`` x its unknown
        view fraction per unit cost (illegal nodes have log-probability -inf)."""
        assert self._view is not None
        g = mission.graph
        n = log_probs.shape[0]
        poses, valid = g.poses[:n], g.valid[:n]
        if mission.graph_view is not None:  # the node feature, already computed this step
            bonus = mission.graph_view[:n].copy()
        else:
            bonus = np.zeros(n)
            bonus[valid] = self._view.unknown_fraction(mission.belief.labels, poses[valid])
        bonus *= mission.takes_photo(poses)  # a move without a photo reveals nothing
        bonus /= np.maximum(g.cost[:n], MIN_COST)
        return int(np.argmax(log_probs + self.config.view_bonus * bonus))
