"""Median replanning time per step of each planner on the same world, in one run.

Replanning time is graph construction (sampling, reachability, GP prediction on the
candidates) plus the planner's decision. Every planner flies the same budget-10 mission
start on test world 1000 with the same seed; search planners use their default
``step_time`` unless overridden with ``--planner-option NAME.KEY=VALUE``.

    .venv/bin/python benchmarks/planner_speed.py [--planners random,greedy,...] [--budget 10]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from ipp3d.cli.benchmark_cmd import parse_planner_options
from ipp3d.evaluation.benchmark import warm_up
from ipp3d.evaluation.runner import run_mission
from ipp3d.mission import MissionConfig
from ipp3d.planners import available_planners, make_planner
from ipp3d.seeding import TEST_SEED0
from ipp3d.world import World, random_orchard

NEEDS_INPUT = {"waypoints"}
"""Planners that need a user file and are skipped by default."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = ",".join(p for p in available_planners() if p not in NEEDS_INPUT)
    ap.add_argument("--planners", default=default)
    ap.add_argument("--budget", type=float, default=10.0)
    ap.add_argument("--world-seed", type=int, default=TEST_SEED0)
    ap.add_argument("--planner-option", action="append", default=[])
    args = ap.parse_args()
    options = parse_planner_options(args.planner_option)
    world = World(random_orchard(args.world_seed))
    warm_up()
    print(f"world {args.world_seed}, budget {args.budget:g}, mission seed 0\n")
    print("| planner | steps | median replan ms | mean replan ms | % discovered |")
    print("|---|---:|---:|---:|---:|")
    for name in args.planners.split(","):
        planner = make_planner(name, options.get(name, {}))
        result = run_mission(world, planner, MissionConfig(budget=args.budget), seed=0)
        ms = np.asarray(result.replan_ms)
        print(
            f"| {name} | {result.mission.steps} | {np.median(ms):.2f} | {ms.mean():.2f} | "
            f"{result.mission.discovered_pct:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
