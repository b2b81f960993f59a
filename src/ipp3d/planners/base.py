"""The planner interface and the registry every front end (CLI, benchmark) uses.

A planner looks at a :class:`~ipp3d.mission.Mission` (belief, GP, current dynamic graph,
budget) and returns a :data:`Decision`: a node index of ``mission.graph`` or a free
:class:`~ipp3d.world.Pose` to fly to in a straight line. Planners register themselves by
name with :func:`register`; :func:`make_planner` builds one from its name and options.
Planners that search until a compute deadline derive from :class:`AnytimePlanner`, which
reads the time from an injectable :data:`Clock` (the search planners from its subclass
:class:`~ipp3d.planners.search.SearchPlanner`, which owns their one anytime loop).
"""

from __future__ import annotations

import abc
import dataclasses
import time
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from ipp3d.config import Config, require
from ipp3d.errors import ConfigError
from ipp3d.mission.config import MissionConfig
from ipp3d.mission.mission import Mission
from ipp3d.world.pose import Pose

Decision = int | Pose
"""A graph node index, or a pose to fly to directly."""

Clock = Callable[[], float]
"""A monotonic time source in seconds (:func:`time.perf_counter` by default)."""


@dataclasses.dataclass(frozen=True)
class PlannerConfig(Config):
    """Options shared by all planners (subclasses add their own)."""

    @classmethod
    def recorded_options(cls, options: dict[str, Any], *, stored: bool = False) -> dict[str, Any]:
        """The options a benchmark folder records for ``options`` (given as on the command
        line): the given ones, plus any option whose default has changed between versions,
        so that a folder never mixes missions flown with two defaults. ``stored`` reads a
        folder's record: an option a folder from before the change left out takes the
        value those missions ran with. Planners whose defaults never changed record the
        given options as they are."""
        return dict(options)


@dataclasses.dataclass(frozen=True)
class SearchConfig(PlannerConfig):
    """The compute budget of an anytime search planner, per decision."""

    step_time: float = 0.5
    """Seconds of search per decision, on the planner's clock: the first iteration always
    runs, every later one starts only while less than ``step_time`` has passed since the
    decision started (its set-up counts), so a decision overruns by at most one
    iteration."""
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

    def mission_config(self, config: MissionConfig) -> MissionConfig:
        """The mission config this planner flies ``config`` with (default: unchanged).

        A planner that only works on one graph kind returns ``config`` with that kind
        (the global-graph planners); :func:`~ipp3d.evaluation.runner.run_mission` calls
        this before it creates the mission.
        """
        return config

    def reset(self, mission: Mission, rng: np.random.Generator) -> None:
        """Start a new mission; ``rng`` is the planner's own random stream."""
        self.rng = rng

    @abc.abstractmethod
    def plan(self, mission: Mission) -> Decision:
        """Choose the next action of ``mission``."""

    def finished(self, mission: Mission) -> bool:
        """Whether the planner has nothing more to do (default: the mission is over)."""
        return mission.done


class AnytimePlanner(Planner):
    """A planner whose search runs until a compute deadline read from :attr:`clock`.

    ``clock`` defaults to :func:`time.perf_counter`; pass another one to the constructor,
    or assign the attribute, to control the time the search sees (a fake clock makes
    the amount of search exactly predictable). It is no config field: a clock is not
    serialisable.
    """

    def __init__(self, config: PlannerConfig | None = None, clock: Clock | None = None) -> None:
        super().__init__(config)
        self.clock: Clock = time.perf_counter if clock is None else clock

    def deadline(self, seconds: float) -> Deadline:
        """A deadline ``seconds`` from now on this planner's clock."""
        return Deadline(self.clock, seconds)


class Deadline:
    """A compute budget of ``seconds`` that started when it was created, on ``clock``."""

    def __init__(self, clock: Clock, seconds: float) -> None:
        self.clock = clock
        self.seconds = seconds
        self.start = clock()
        self.end = self.start + seconds

    def elapsed(self) -> float:
        """Seconds since the start (reads the clock)."""
        return self.clock() - self.start

    def expired(self) -> bool:
        """Whether the budget is spent (reads the clock)."""
        return self.clock() >= self.end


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


def recorded_options(name: str, options: dict[str, Any], *, stored: bool = False) -> dict[str, Any]:
    """What a benchmark folder records for planner ``name`` run with ``options``
    (:meth:`PlannerConfig.recorded_options`); a name no longer registered keeps its record."""
    cls = _REGISTRY.get(name)
    if cls is None:
        return dict(options)
    return cls.config_class.recorded_options(options, stored=stored)


def make_planner(name: str, options: dict[str, Any] | None = None) -> Planner:
    """Build the planner ``name`` with its config built from ``options``."""
    cls = planner_class(name)
    return cls(cls.config_class.from_dict(dict(options or {}), prefix=f"{name}."))
