"""Argument helpers shared by the commands."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import yaml

from ipp3d.config import parse_yaml, yaml_error_line
from ipp3d.errors import ConfigError
from ipp3d.mission.config import MissionConfig
from ipp3d.world.families import available_families, make_scenario
from ipp3d.world.scenario import Scenario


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


BUDGET_HELP = (
    f"path budget (default: the config's budget from --config/--set, else "
    f"{MissionConfig.budget:g}); giving --budget and a different config budget is an error"
)
"""``--budget`` help shared by the commands that fly missions."""


def add_budget_arg(p: argparse.ArgumentParser) -> None:
    """``--budget``, defaulting to the mission config's ``budget``."""
    p.add_argument("--budget", type=positive_float, default=None, help=BUDGET_HELP)


def _config_sets_budget(args: argparse.Namespace) -> bool:
    """Whether ``--config`` or ``--set`` gives ``budget`` explicitly."""
    if any(item.partition("=")[0].strip() == "budget" for item in args.overrides):
        return True
    if args.config is None:
        return False
    data = yaml.safe_load(args.config.read_text())  # already read and checked by the loader
    return isinstance(data, dict) and "budget" in data


def load_mission_config_with_budget(args: argparse.Namespace) -> MissionConfig:
    """The mission config with ``--budget`` applied: one budget, flown and recorded.

    Without ``--budget`` the config's budget is used (``MissionConfig.budget`` unless
    ``--config``/``--set`` give one). ``--budget`` and a different explicit config budget
    is a :class:`ConfigError`.
    """
    config = load_mission_config(args)
    if args.budget is None:
        return config
    if config.budget != args.budget and _config_sets_budget(args):
        raise ConfigError(
            f"--budget {args.budget:g} conflicts with budget {config.budget:g} from "
            "--config/--set; give the budget once"
        )
    return config.replace(budget=args.budget)


def parse_option_value(item: str, raw: str) -> Any:
    """The YAML value of the planner option ``item`` (``KEY=VALUE``)."""
    try:
        return parse_yaml(raw)
    except yaml.YAMLError as exc:
        raise ConfigError(
            f"planner option {item!r}: value is not valid YAML ({yaml_error_line(exc)})"
        ) from None
    except ConfigError as exc:
        raise ConfigError(f"planner option {item!r}: {exc}") from None


def add_scenario_arg(p: argparse.ArgumentParser) -> None:
    """``--scenario``: the name of a registered world family (default ``random``).

    ``realistic-orchard`` is the paper's Sec. IV-E orchard; its protocol flies it with
    ``--budget 7.5`` (:data:`~ipp3d.world.realistic.REALISTIC_BUDGET`).
    """
    p.add_argument("--scenario", choices=sorted(available_families()), default="random")


def load_scenario(
    family: str, seed: int, config: MissionConfig, scenario_file: Path | None = None
) -> Scenario:
    """The scenario of ``scenario_file``, or world family ``family``'s for ``seed``.

    A generated world takes its family's config from ``config``
    (:meth:`MissionConfig.world_config`).
    """
    if scenario_file is not None:
        return Scenario.load(scenario_file)
    return make_scenario(family, seed, config.world_config(family))
