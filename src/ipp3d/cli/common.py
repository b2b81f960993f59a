"""Argument helpers shared by the commands."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ipp3d.errors import ConfigError, Ipp3dError
from ipp3d.mission.config import MissionConfig
from ipp3d.world.generate import OrchardConfig, grid_orchard, random_orchard
from ipp3d.world.realistic import realistic_orchard
from ipp3d.world.scenario import Scenario

SCENARIOS = {
    "random": random_orchard,
    "grid": grid_orchard,
    "realistic-orchard": realistic_orchard,
}
"""Generated scenario families selectable with ``--scenario``. ``realistic-orchard`` is the
paper's Sec. IV-E orchard (its own fixed geometry; the protocol flies it with
``--budget 7.5``, :data:`~ipp3d.world.realistic.REALISTIC_BUDGET`)."""


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def seed_int(text: str) -> int:
    """argparse type: a non-negative integer seed."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def add_override_arg(p: argparse.ArgumentParser, example: str = "graph.k=30") -> None:
    """Repeated ``--set key=value`` config overrides (collected in ``args.overrides``)."""
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"override a config field, e.g. --set {example} (repeatable)",
    )


def add_config_args(p: argparse.ArgumentParser) -> None:
    """``--config FILE`` and repeated ``--set key=value`` overrides."""
    p.add_argument("--config", type=Path, help="mission config YAML (see configs/)")
    add_override_arg(p)


def load_mission_config(args: argparse.Namespace) -> MissionConfig:
    """The mission config from ``--config`` and ``--set``."""
    config = MissionConfig.from_yaml(args.config) if args.config else MissionConfig()
    return config.with_overrides(args.overrides)


def make_scenario(
    name: str, seed: int, orchard: OrchardConfig, scenario_file: Path | None = None
) -> Scenario:
    """A scenario from a file, or generated from a family name and a seed."""
    if scenario_file is not None:
        return Scenario.load(scenario_file)
    try:
        generate = SCENARIOS[name]
    except KeyError:
        raise ConfigError(
            f"unknown scenario {name!r} (available: {', '.join(SCENARIOS)})"
        ) from None
    try:
        return generate(seed, orchard)
    except ValueError as exc:
        if isinstance(exc, Ipp3dError):
            raise
        raise ConfigError(str(exc)) from None
