"""``ipp3d world``: write a generated scenario to a JSON/YAML file to inspect or edit."""

from __future__ import annotations

import argparse
from pathlib import Path

from ipp3d.cli.common import (
    add_config_args,
    add_scenario_arg,
    load_mission_config,
    load_scenario,
    seed_int,
)
from ipp3d.io import prepare_out_file, writing_output
from ipp3d.world.world import World


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the command."""
    p = sub.add_parser("world", help="export a generated scenario file")
    add_scenario_arg(p)
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--out", type=Path, required=True, help="file ending in .json or .yaml")
    add_config_args(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Generate, validate and save."""
    config = load_mission_config(args)
    scenario = load_scenario(args.scenario, args.seed, config)
    World(scenario)
    prepare_out_file(args.out)
    with writing_output(args.out):
        scenario.save(args.out)
    parts = [f"{len(scenario.trees)} trees"]
    crowns = getattr(scenario, "crowns", ())
    if crowns:
        parts.append(f"{len(crowns)} crowns")
    if scenario.obstacles:
        parts.append(f"{len(scenario.obstacles)} obstacles")
    print(f"wrote {args.out} ({', '.join(parts)}, {len(scenario.targets)} targets)")
    return 0
