"""How planners spend their budget: turns in place, altitude, graph fullness.

Flies each planner on the main protocol's test worlds (the benchmark's seeds: world
``seed0 + w``, trial ``t``) and reports, over all missions:

- the share of steps that turn in place (same position, new yaw) and the share of the
  found targets that were found on such steps;
- the mean altitude of the flown path (per step, after the step) against the mean
  altitude of the targets;
- the share of steps whose dynamic graph holds all K sampled positions.

    .venv/bin/python benchmarks/behaviour.py --planners rl,greedy,random --worlds 25 \\
        --trials 4 [--set sensor.occlusion=false] [--planner-option rl.model=NAME] \\
        [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
from tqdm import tqdm

from ipp3d.cli.benchmark_cmd import parse_planner_options
from ipp3d.evaluation.runner import run_mission
from ipp3d.mission import Mission, MissionConfig
from ipp3d.planners import make_planner
from ipp3d.seeding import TEST_SEED0
from ipp3d.world import World, random_orchard

POSITION_TOL = 1e-12
"""Two poses closer than this (per coordinate) share a position: the step was a turn."""


class _Recorder:
    """Per-step record of one mission, filled through ``run_mission``'s ``on_step``."""

    def __init__(self) -> None:
        self.turn: list[bool] = []
        self.new_targets: list[int] = []
        self.altitude: list[float] = []
        self.full_graph: list[bool] = []
        self._last: tuple[np.ndarray, int] | None = None

    def __call__(self, mission: Mission) -> None:
        position, found = mission.pose.position, mission.targets_found
        k = mission.config.graph.k
        if self._last is not None:
            before, found_before = self._last
            self.turn.append(bool(np.all(np.abs(position - before) < POSITION_TOL)))
            self.new_targets.append(found - found_before)
            self.altitude.append(float(position[2]))
        if not mission.done:
            self.full_graph.append(mission.graph.n_positions == k + 1)
        self._last = (position.copy(), found)


def measure(
    planner_name: str,
    config: MissionConfig,
    worlds: int,
    trials: int,
    seed0: int,
    options: dict | None = None,
):
    """The behaviour figures of one planner (with ``options``) over ``worlds`` x ``trials``
    missions."""
    turn = targets = targets_on_turns = steps = 0
    altitude: list[float] = []
    target_z: list[float] = []
    full = graphs = 0
    pct: list[float] = []
    bar = tqdm(total=worlds * trials, desc=planner_name, unit="mission")
    for w in range(worlds):
        world = World(random_orchard(seed0 + w))
        target_z.extend(world.scenario.targets[:, 2].tolist())
        for t in range(trials):
            rec = _Recorder()
            result = run_mission(
                world,
                make_planner(planner_name, options),
                config,
                seed=(seed0 + w, t),
                on_step=rec,
            )
            turns = np.asarray(rec.turn, dtype=bool)
            new = np.asarray(rec.new_targets)
            steps += turns.size
            turn += int(turns.sum())
            targets += int(new.sum())
            targets_on_turns += int(new[turns].sum())
            altitude.extend(rec.altitude)
            full += sum(rec.full_graph)
            graphs += len(rec.full_graph)
            pct.append(result.mission.discovered_pct)
            bar.update()
    bar.close()
    return {
        "planner": planner_name,
        "missions": worlds * trials,
        "discovered_pct": round(float(np.mean(pct)), 2),
        "steps_per_mission": round(steps / (worlds * trials), 1),
        "turn_in_place_pct": round(100.0 * turn / max(steps, 1), 1),
        "targets_on_turns_pct": round(100.0 * targets_on_turns / max(targets, 1), 1),
        "mean_altitude": round(float(np.mean(altitude)), 3),
        "mean_target_altitude": round(float(np.mean(target_z)), 3),
        "full_graph_pct": round(100.0 * full / max(graphs, 1), 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planners", default="rl,greedy,random")
    ap.add_argument("--worlds", type=int, default=25)
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--seed0", type=int, default=TEST_SEED0)
    ap.add_argument("--budget", type=float, default=10.0)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument(
        "--planner-option",
        action="append",
        default=[],
        metavar="PLANNER.KEY=VALUE",
        help="a planner option, e.g. rl.model=dynamic-k20 (repeatable)",
    )
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = ap.parse_args()
    config = MissionConfig(budget=args.budget).with_overrides(args.overrides)
    options = parse_planner_options(args.planner_option)
    rows = [
        measure(name, config, args.worlds, args.trials, args.seed0, options.get(name))
        for name in args.planners.split(",")
    ]
    cols = list(rows[0])
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for row in rows:
        print("| " + " | ".join(str(row[c]) for c in cols) + " |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
