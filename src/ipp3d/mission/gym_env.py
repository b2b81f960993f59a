"""Gymnasium environment around :class:`~ipp3d.mission.Mission` for RL users.

Importing this module registers ``ipp3d/DynamicGraphIPP-v0``::

    import gymnasium as gym
    import ipp3d.mission.gym_env  # noqa: F401  (registers the id)
    env = gym.make("ipp3d/DynamicGraphIPP-v0", scenario="grid")
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ipp3d.errors import ConfigError, IllegalActionError
from ipp3d.graph.features import FEATURE_BOUND, length_unit, n_node_features, node_features
from ipp3d.mission.config import MissionConfig
from ipp3d.mission.mission import Mission
from ipp3d.seeding import SEED_BOUND, TRAINING_SEED0
from ipp3d.world.families import make_scenario
from ipp3d.world.scenario import Scenario
from ipp3d.world.world import World

ENV_ID = "ipp3d/DynamicGraphIPP-v0"
FAMILY_MIX_SEPARATOR = "+"
"""Joins the world families of a mixed ``scenario`` ("grid+random")."""
MAX_BUDGET = 1000.0
"""Upper bound of the budget in the observation space."""
MU_TH_BOUND = 10.0
"""``reward.mu_th`` lies in ``[-MU_TH_BOUND, MU_TH_BOUND]`` (a finite observation box)."""


class DynamicGraphIPPEnv(gym.Env):
    """Informative path planning on the dynamic graph.

    ## Action Space
    ``Discrete(L)`` with ``L = (K + 1) |D|``: the node index of the current dynamic graph.
    Use ``obs["action_mask"]`` (or :meth:`action_masks`) to pick legal nodes only.

    ## Observation Space
    A ``Dict`` holding everything ipp3d's own policy reads: ``nodes`` (``L x 9`` float32
    node features, ``L x 10`` with ``graph.view_feature``, see
    :mod:`ipp3d.graph.features`), ``action_mask`` (``L`` int8, 1 = legal), ``valid``
    (``L`` int8, 1 = a real node, 0 = padding), ``current`` (the index of the node that is
    the robot's current pose), ``mu_th`` (``[reward.mu_th]`` float32, the UCB threshold of
    the high-interest set) and ``budget`` (``[remaining / B, B]`` float32).

    ## Rewards
    ``alpha * r_e + delta * r_u`` (docs/design.md, Mission and reward); ``info`` carries
    the step's parts as ``reward_exploration`` (``r_e``) and ``reward_targets`` (``r_u``).

    ## Starting State
    The scenario's start pose after a 360-degree scan; a new world per episode (drawn
    from the reset seed) unless ``world_seed`` or ``scenario_file`` fixes it; the budget
    is uniform in ``budget_range``.

    ## Episode End
    Terminated when no legal action remains; truncated after ``max_steps`` env steps.
    An illegal action (an integer that is out of range or masked out) changes nothing,
    gives reward 0 and sets ``info["illegal_action"]``; an action that is not an integer
    (a float, a string, None, an array of several values) is an
    :class:`~ipp3d.errors.IllegalActionError`.

    ## Arguments
    ``scenario`` (a world family of :func:`~ipp3d.world.families.available_families`:
    "grid" is the training layout, "random" the test layout; several joined by "+", such
    as "grid+random", draw each episode's family uniformly from the reset seed), ``config``
    (:class:`MissionConfig`; the family's own config comes from
    :meth:`~MissionConfig.world_config`), ``budget_range`` (low, high), ``world_seed``,
    ``scenario_file``.

    ## Attributes
    ``mission``: the :class:`~ipp3d.mission.Mission` being flown (``None`` before the
    first reset); the warm start's teacher (a planner) plans on it, training itself reads
    only the observation.
    """

    def __init__(
        self,
        scenario: str = "grid",
        config: MissionConfig | None = None,
        budget_range: tuple[float, float] = (7.0, 9.0),
        world_seed: int | None = None,
        scenario_file: str | None = None,
        budget_horizon: float | None = None,
    ) -> None:
        lo, hi = budget_range
        if not 0 < lo <= hi <= MAX_BUDGET:
            raise ConfigError(f"budget_range must satisfy 0 < low <= high, got {budget_range}")
        if budget_horizon is not None and not (
            math.isfinite(budget_horizon) and budget_horizon > 0
        ):
            raise ConfigError(f"budget_horizon must be null or > 0, got {budget_horizon}")
        self.budget_horizon = budget_horizon
        """The node features show the budget through a window of this many metres, as
        ``rl.budget_horizon`` does (None: the whole budget)."""
        self.scenario = scenario
        self.config = config or MissionConfig()
        mu_th = self.config.reward.mu_th
        if not -MU_TH_BOUND <= mu_th <= MU_TH_BOUND:
            raise ConfigError(
                f"reward.mu_th must lie in [-{MU_TH_BOUND:g}, {MU_TH_BOUND:g}], got {mu_th}"
            )
        self.families = scenario_families(scenario)
        if len(set(self.families)) != len(self.families):
            raise ConfigError(f"scenario {scenario!r} names a world family twice")
        # unknown families fail here
        self._world_configs = {f: self.config.world_config(f) for f in self.families}
        self.budget_range = (float(lo), float(hi))
        self.world_seed = world_seed
        self._fixed_world = World(Scenario.load(scenario_file)) if scenario_file else None
        n_nodes = self.config.graph.n_nodes
        n_features = n_node_features(self.config.graph.view_feature)
        self.action_space = spaces.Discrete(n_nodes)
        self.observation_space = spaces.Dict(
            {
                "nodes": spaces.Box(
                    -FEATURE_BOUND, FEATURE_BOUND, (n_nodes, n_features), np.float32
                ),
                "action_mask": spaces.MultiBinary(n_nodes),
                "valid": spaces.MultiBinary(n_nodes),
                "current": spaces.Discrete(n_nodes),
                "mu_th": spaces.Box(-MU_TH_BOUND, MU_TH_BOUND, (1,), np.float32),
                "budget": spaces.Box(
                    np.zeros(2, np.float32), np.array([1.0, MAX_BUDGET], np.float32)
                ),
            }
        )
        self.mission: Mission | None = None
        self._env_steps = 0

    def draw_world_seed(self) -> int:
        """A world seed from the env's generator, in ``[TRAINING_SEED0, SEED_BOUND)``:
        never a seed kept for evaluation."""
        return int(self.np_random.integers(TRAINING_SEED0, SEED_BOUND))

    def _world(self) -> World:
        if self._fixed_world is not None:
            return self._fixed_world
        family = self.families[0]
        if len(self.families) > 1:  # a single family draws nothing: its episodes stay as they were
            family = self.families[int(self.np_random.integers(len(self.families)))]
        seed = self.world_seed if self.world_seed is not None else self.draw_world_seed()
        return World(make_scenario(family, seed, self._world_configs[family]))

    def _obs(self) -> dict[str, Any]:
        m = self.mission
        assert m is not None
        nodes = node_features(
            m.graph,
            m.graph_mean,
            m.graph_var,
            m.remaining_budget,
            m.budget,
            view=m.graph_view,
            unit=length_unit(m.config.sensor),
            horizon=self.budget_horizon,
        )
        return {
            "nodes": nodes,
            "action_mask": m.graph.legal.astype(np.int8),
            "valid": m.graph.valid.astype(np.int8),
            "current": np.int64(m.graph.current),
            "mu_th": np.array([m.config.reward.mu_th], dtype=np.float32),
            "budget": np.array([m.remaining_budget / m.budget, m.budget], dtype=np.float32),
        }

    def _info(self, **extra: Any) -> dict[str, Any]:
        m = self.mission
        assert m is not None
        return {
            "discovered_pct": m.discovered_pct,
            "targets_found": m.targets_found,
            "budget_used": m.budget_used,
            "collisions": m.collisions,
            **extra,
        }

    def action_masks(self) -> np.ndarray:
        """Boolean mask of legal actions (the convention of maskable PPO libraries)."""
        assert self.mission is not None
        return self.mission.graph.legal.copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        world = self._world()
        budget = float(self.np_random.uniform(*self.budget_range))
        mission_seed = int(self.np_random.integers(SEED_BOUND))
        self.mission = Mission(world, self.config, seed=mission_seed, budget=budget)
        self._env_steps = 0
        return self._obs(), self._info()

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        m = self.mission
        if m is None:
            raise RuntimeError("call reset() before step()")
        a = node_index(action)
        self._env_steps += 1
        if not 0 <= a < m.graph.legal.shape[0] or not m.graph.legal[a] or m.done:
            truncated = self._env_steps >= self.config.max_steps
            return self._obs(), 0.0, m.terminated, truncated, self._info(illegal_action=True)
        result = m.step(a)
        r = result.reward
        info = self._info(
            illegal_action=False,
            reward_exploration=r.exploration,
            reward_targets=r.targets,
            collided=result.collided,
        )
        truncated = m.truncated or self._env_steps >= self.config.max_steps
        return self._obs(), float(r.total), m.terminated, truncated and not m.terminated, info


_SHOWN_ACTION_CHARS = 60
"""Longest action representation quoted in an error message."""


def node_index(action: Any) -> int:
    """The node index ``action`` names: a Python or numpy integer, or a 0-d integer array
    (what ``Discrete.sample()`` and vectorised envs give). Anything else (a float, even
    1.0, a string, a bool, None, an array of several values) is an IllegalActionError:
    truncating or parsing it would fly a node nobody chose."""
    if isinstance(action, np.ndarray) and action.ndim == 0:
        action = action[()]
    if isinstance(action, int | np.integer) and not isinstance(action, bool):
        return int(action)
    shown = repr(action)
    if len(shown) > _SHOWN_ACTION_CHARS:
        shown = shown[:_SHOWN_ACTION_CHARS] + "..."
    raise IllegalActionError(
        f"action must be an integer node index, got {shown} ({type(action).__name__})"
    )


def scenario_families(scenario: str) -> tuple[str, ...]:
    """The world families a ``scenario`` names ("grid+random" -> grid, random)."""
    return tuple(part.strip() for part in scenario.split(FAMILY_MIX_SEPARATOR))


def register_envs() -> None:
    """Register the environment id with gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point=f"{__name__}:DynamicGraphIPPEnv")


register_envs()
