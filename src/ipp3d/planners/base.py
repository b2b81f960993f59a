"""The planner interface and the registry every front end (CLI, benchmark) uses.

A planner looks at a :class:`~ipp3d.mission.Mission` (belief, GP, current dynamic graph,
budget) and returns a :data:`Decision`: a node index of ``mission.graph`` or a free
:class:`~ipp3d.world.Pose` to fly to in a straight line. Planners register themselves by
name with :func:`register`; :func:`make_planner` builds one from its name and options.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from ipp3d.config import Config, require
from ipp3d.errors import ConfigError
from ipp3d.mission.mission import Mission
from ipp3d.world.pose import Pose

Decision = int | Pose
"""A graph node index, or a pose to fly to directly."""


@dataclasses.dataclass(frozen=True)
class PlannerConfig(Config):
    """Options shared by all planners (subclasses add their own)."""


@dataclasses.dataclass(frozen=True)
class SearchConfig(PlannerConfig):
    """The compute budget of an anytime search planner, per decision."""

    step_time: float = 0.5
    """Seconds of search per decision; the search checks the clock every iteration."""
    max_iterations: int = 0
    """Search iterations per decision (0 = until ``step_time``). With a limit the search
    is deterministic given the planner's generator, as long as the limit is reached
    before ``step_time``."""

    def __post_init__(self) -> None:
        require(self.step_time > 0, "step_time must be > 0")
        require(self.max_iterations >= 0, "max_iterations must be >= 0")


class Planner(abc.ABC):
    """Base class of all planners."""

    name: ClassVar[str] = ""
    config_class: ClassVar[type[PlannerConfig]] = PlannerConfig

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config if config is not None else self.config_class()
        self.rng = np.random.default_rng(0)

    def reset(self, mission: Mission, rng: np.random.Generator) -> None:
        """Start a new mission; ``rng`` is the planner's own random stream."""
        self.rng = rng

    @abc.abstractmethod
    def plan(self, mission: Mission) -> Decision:
        """Choose the next action of ``mission``."""

    def finished(self, mission: Mission) -> bool:
        """Whether the planner has nothing more to do (default: the mission is over)."""
        return mission.done


PlannerFactory = Callable[..., Planner]
_REGISTRY: dict[str, type[Planner]] = {}


def register(cls: type[Planner]) -> type[Planner]:
    """Class decorator: make a planner available by its ``name``."""
    if not cls.name:
        raise ValueError(f"{cls.__qualname__} needs a non-empty name")
    if cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls:
        raise ValueError(f"a planner named {cls.name!r} is already registered")
    _REGISTRY[cls.name] = cls
    return cls


def unregister(name: str) -> None:
    """Remove a registered planner (for planners defined only for a while, as in tests)."""
    _REGISTRY.pop(name, None)


def available_planners() -> list[str]:
    """Names of all registered planners, sorted."""
    return sorted(_REGISTRY)


def planner_class(name: str) -> type[Planner]:
    """The class registered as ``name``; ConfigError listing the known names otherwise."""
    try:
        return _REGISTRY[name]
    except KeyError:
        known = ", ".join(available_planners())
        raise ConfigError(f"unknown planner {name!r} (available: {known})") from None


def make_planner(name: str, options: dict[str, Any] | None = None) -> Planner:
    """Build the planner ``name`` with its config built from ``options``."""
    cls = planner_class(name)
    return cls(cls.config_class.from_dict(dict(options or {}), prefix=f"{name}."))
