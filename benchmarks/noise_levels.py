"""How much each planner loses to perception and localisation noise, paired per world.

Flies every planner of ``--planners`` on the same test worlds (from 1000) with the
rendered camera at the noise levels ``none``, ``moderate`` and ``strong`` (perception
noise :data:`~ipp3d.sensing.rendered_config.NOISE_LEVELS` together with pose drift
:data:`~ipp3d.mission.localisation.DRIFT_LEVELS`), and with the voxel camera for
reference. Reports the mean discovered percentage per planner and level and its drop
from the planner's own noise-free (rendered) figure, paired per world (mean difference
and its standard error over worlds), beside the false detections, collisions, final
position error and map agreement.

    .venv/bin/python benchmarks/noise_levels.py [--planners greedy,random,rl] [--worlds 5]
        [--budget 10] [--scenario random] [--seed0 1000] [--trials 1]
        [--config configs/realistic-orchard-metric.yaml] [--out bench/noise-levels]

``--config`` is a mission YAML (its sensor's range and field of view are kept; the levels
set the sensor model and the noise); ``--budget`` then defaults to the config's. Pairs
are per world and trial.

A planner may carry options in brackets, ``rl[model=dynamic-k20]`` or
``mcts[step_time=0.1]`` (several separated by ``;``).

Writes ``missions.csv`` (one row per mission) and ``noise_levels.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
from tqdm import tqdm

from ipp3d.evaluation.runner import run_mission
from ipp3d.io import atomic_write_text, write_csv
from ipp3d.mission import MissionConfig
from ipp3d.mission.localisation import DRIFT_LEVELS
from ipp3d.planners import make_planner
from ipp3d.seeding import TEST_SEED0
from ipp3d.sensing.rendered_config import NOISE_LEVELS, PerceptionNoiseConfig
from ipp3d.world import World, make_scenario

LEVELS = ("voxel", "none", "moderate", "strong")
"""``voxel``: the default voxel camera; the others: the rendered camera at that noise."""
COLUMNS = (
    "planner", "level", "world", "trial", "discovered_pct", "targets_found", "steps", "budget_used",
    "detections",
    "false_detections", "collisions", "final_position_error_m", "map_occupied_iou",
    "map_free_wrong",
)  # fmt: skip


def level_config(base: MissionConfig, level: str) -> MissionConfig:
    """The mission config of one noise level."""
    if level == "voxel":
        return base
    noise = PerceptionNoiseConfig(**NOISE_LEVELS[level])
    sensor = base.sensor.replace(model="rendered", noise=noise)
    rates = {"position_sigma_m": 0.0, "yaw_sigma_rad": 0.0, **DRIFT_LEVELS[level]}
    drift = base.localisation.replace(**rates)  # the level's drift; clearance_sigmas kept
    return base.replace(sensor=sensor, localisation=drift)


def split_planners(text: str) -> list[str]:
    """The planner specs of ``--planners``: split at the commas outside brackets."""
    specs, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += {"[": 1, "]": -1}.get(ch, 0)
        if ch == "," and depth == 0:
            specs.append(text[start:i])
            start = i + 1
    specs.append(text[start:])
    return [s.strip() for s in specs if s.strip()]


def parse_planner(spec: str) -> tuple[str, dict[str, object]]:
    """``name[key=value;...]`` -> (name, options), values read as YAML scalars."""
    import yaml

    name, _, rest = spec.partition("[")
    options: dict[str, object] = {}
    if rest:
        for item in rest.removesuffix("]").split(";"):
            key, _, value = item.partition("=")
            options[key.strip()] = yaml.safe_load(value)
    return name.strip(), options


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planners", default="greedy,random,rl")
    ap.add_argument("--worlds", type=int, default=5)
    ap.add_argument("--budget", type=float, default=None, help="default: the config's, or 10")
    ap.add_argument("--scenario", default="random")
    ap.add_argument("--seed0", type=int, default=TEST_SEED0, help="first world seed")
    ap.add_argument("--trials", type=int, default=1, help="missions per world (mission seeds)")
    ap.add_argument("--config", type=Path, default=None, help="mission config YAML")
    ap.add_argument(
        "--levels", default=",".join(LEVELS), help="levels to fly (of: voxel, none, ...)"
    )
    ap.add_argument("--out", type=Path, default=Path("bench/noise-levels"))
    args = ap.parse_args()
    levels = [lv for lv in args.levels.split(",") if lv]
    unknown = sorted(set(levels) - set(LEVELS))
    if unknown or "none" not in levels:
        ap.error(f"--levels: {unknown or 'none'} (levels: {', '.join(LEVELS)}; 'none' is needed)")
    planners = split_planners(args.planners)
    specs = {p: parse_planner(p) for p in planners}
    base = MissionConfig.from_yaml(args.config) if args.config else MissionConfig(budget=10.0)
    if args.budget is not None:
        base = base.replace(budget=args.budget)
    worlds = [args.seed0 + w for w in range(args.worlds)]
    units = [(w, t) for w in worlds for t in range(args.trials)]
    rows: list[dict[str, object]] = []
    jobs = [(p, lv, u) for p in planners for lv in levels for u in units]
    for planner_name, level, (seed, trial) in tqdm(jobs, desc="missions", unit="mission"):
        world = World(make_scenario(args.scenario, seed))
        name, options = specs[planner_name]
        result = run_mission(world, make_planner(name, options), level_config(base, level),
                             seed=(seed, trial))  # fmt: skip
        s = result.summary()
        rows.append({
            "planner": planner_name, "level": level, "world": seed, "trial": trial,
            "discovered_pct": s["discovered_pct"], "targets_found": s["targets_found"],
            "steps": s["steps"], "budget_used": s["budget_used"],
            "detections": s.get("detections", ""),
            "false_detections": s.get("false_detections", ""),
            "collisions": s["collisions"],
            "final_position_error_m": s.get("final_position_error_m", ""),
            "map_occupied_iou": s.get("map_occupied_iou", ""),
            "map_free_wrong": s.get("map_free_wrong", ""),
        })  # fmt: skip
    write_csv(args.out / "missions.csv", COLUMNS, rows)

    def values(planner: str, level: str, key: str) -> np.ndarray:
        got = {
            (r["world"], r["trial"]): r[key]
            for r in rows
            if r["planner"] == planner and r["level"] == level
        }
        return np.array([float(got[u]) if got[u] != "" else np.nan for u in units])

    trials = "one trial" if args.trials == 1 else f"{args.trials} trials per world"
    pairs = "world" if args.trials == 1 else "world and trial"
    lines = [
        f"# Noise levels ({args.scenario}, worlds {worlds[0]}-{worlds[-1]}, budget "
        f"{base.budget:g}, {trials})",
        "",
        "Drop: the planner's discovered % at the level minus its noise-free rendered figure,",
        f"paired per {pairs} (mean +- standard error over the {len(units)} pairs).",
        "",
        "| planner | level | discovered % | drop (pp) | steps | false det. | collisions | "
        "final pos. error m | map IoU | free wrong |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    n = len(units)
    for planner in planners:
        clean = values(planner, "none", "discovered_pct")
        for level in levels:
            found = values(planner, level, "discovered_pct")
            diff = found - clean
            se = float(diff.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0
            cells = [
                f"{np.nanmean(values(planner, level, k)):.3g}"
                if not np.all(np.isnan(values(planner, level, k)))
                else "-"
                for k in ("steps", "false_detections", "collisions", "final_position_error_m",
                          "map_occupied_iou", "map_free_wrong")
            ]  # fmt: skip
            lines.append(
                f"| {planner} | {level} | {found.mean():.2f} | {diff.mean():+.2f} +- {se:.2f} | "
                + " | ".join(cells)
                + " |"
            )
    text = "\n".join(lines) + "\n"
    print(text)
    atomic_write_text(args.out / "noise_levels.md", text)


if __name__ == "__main__":
    main()
