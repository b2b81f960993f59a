"""Median replanning time per step of each planner on the same world, in one run.

Replanning time is graph construction (sampling, reachability, GP prediction on the
candidates) plus the planner's decision. Every planner flies the same budget-10 mission
start on test world 1000 with the same seed; search planners use their default
``step_time`` unless overridden with ``--planner-option NAME.KEY=VALUE``. The global-graph
planners (``catnipp-*``) fly the same start on the global graph (CAtNIPP's 200 positions).

Each row also gives its ratio to ``rl`` measured in the same run (the baseline) and, where
the planner has one, its speed goal: ``catnipp-g`` at most 30 ms and ``catnipp-ts`` at most
1 s of mean replanning per step (the paper measured 1.28 s and 44.51 s). A planner whose
shipped model is missing is reported as skipped.

    .venv/bin/python benchmarks/planner_speed.py [--planners random,greedy,...] [--budget 10]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from ipp3d.cli.benchmark_cmd import parse_planner_options
from ipp3d.errors import ConfigError
from ipp3d.evaluation.benchmark import warm_up
from ipp3d.evaluation.runner import run_mission
from ipp3d.mission import MissionConfig
from ipp3d.planners import available_planners, make_planner
from ipp3d.seeding import TEST_SEED0
from ipp3d.world import World, random_orchard

NEEDS_INPUT = {"waypoints"}
"""Planners that need a user file and are skipped by default."""
BASELINE = "rl"
"""Planner every row is compared with (measured first, in the same run)."""
GOAL_MS = {"catnipp-g": 30.0, "catnipp-ts": 1000.0}
"""Mean replanning ms/step goals."""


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
    print(
        f"| planner | steps | median replan ms | mean replan ms | mean / {BASELINE} | goal |"
        " % discovered |"
    )
    print("|---|---:|---:|---:|---:|---|---:|")
    names = args.planners.split(",")
    names = [BASELINE] + [n for n in names if n != BASELINE]
    base_ms = None
    for name in names:
        try:
            planner = make_planner(name, options.get(name, {}))
        except ConfigError as exc:
            print(f"| {name} | skipped: {exc} | | | | | |", flush=True)
            continue
        result = run_mission(world, planner, MissionConfig(budget=args.budget), seed=0)
        ms = np.asarray(result.replan_ms)
        base_ms = ms.mean() if name == BASELINE else base_ms
        ratio = f"{ms.mean() / base_ms:.2f}x" if base_ms else ""
        goal = GOAL_MS.get(name)
        verdict = f"<= {goal:g} ms: {'met' if ms.mean() <= goal else 'MISSED'}" if goal else ""
        print(
            f"| {name} | {result.mission.steps} | {np.median(ms):.2f} | {ms.mean():.2f} | "
            f"{ratio} | {verdict} | {result.mission.discovered_pct:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
