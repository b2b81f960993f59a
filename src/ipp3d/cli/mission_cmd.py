"""``ipp3d mission``: fly one mission and write its summary, trajectory and pictures."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import yaml
from tqdm import tqdm

from ipp3d.cli.common import (
    MISSION_FILES,
    SUMMARY_FILE,
    add_budget_arg,
    add_config_args,
    add_scenario_arg,
    claim_out_dir,
    discard_new_folder,
    load_mission_config_with_budget,
    load_scenario,
    out_path,
    parse_option_value,
    seed_int,
)
from ipp3d.errors import ConfigError, OutputError
from ipp3d.evaluation.runner import TRAJECTORY_COLUMNS, run_mission
from ipp3d.io import (
    atomic_write_text,
    exclusive_folder,
    path_exists,
    remove_stale_temps,
    write_csv,
    write_json,
    writing_output,
)
from ipp3d.mission.config import MissionConfig
from ipp3d.mission.mission import Mission
from ipp3d.planners import available_planners, make_planner
from ipp3d.planners.base import Planner, recorded_options
from ipp3d.planners.waypoints import WaypointsPlanner
from ipp3d.world.scenario import Scenario
from ipp3d.world.world import World


def parse_options(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` planner options (values parsed as YAML)."""
    options: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"planner option {item!r}: expected KEY=VALUE")
        options[key] = parse_option_value(item, raw)
    return options


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the command."""
    p = sub.add_parser("mission", help="run one mission and write its outputs")
    p.add_argument("--planner", default="greedy", help=f"one of: {', '.join(available_planners())}")
    add_scenario_arg(p)
    p.add_argument("--seed", type=seed_int, default=0, help="fixes the world and the mission")
    add_budget_arg(p)
    p.add_argument(
        "--out", type=out_path, default=Path("out"), help="output folder, checked before flying"
    )
    p.add_argument("--scenario-file", type=Path, help="JSON/YAML scenario instead of --scenario")
    p.add_argument("--path", type=Path, help="waypoint file (CSV/JSON) for --planner waypoints")
    p.add_argument("--checkpoint", type=Path, help="policy weights or run folder for --planner rl")
    p.add_argument("--gif", action="store_true", help="also write mission.gif step by step")
    p.add_argument(
        "--html",
        action="store_true",
        help="also write mission.html: interactive 3D scene with a step slider (self-contained; "
        "with sensor.model=rendered, also the camera picture of each step)",
    )
    p.add_argument(
        "--mcap",
        action="store_true",
        help="also write mission.mcap: the flight log in ROS 2 messages (Foxglove, ros2 bag, "
        "ipp3d replay)",
    )
    p.add_argument(
        "--camera-frames",
        action="store_true",
        help="also write camera/step_NNNN.png: the last range image and detections of every "
        "step (sensor.model=rendered)",
    )
    p.add_argument("--no-occlusion", action="store_true", help="see-through sensor mode")
    p.add_argument(
        "--planner-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="planner config field (repeatable)",
    )
    add_config_args(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Validate every input, fly the mission, then write the outputs."""
    config = load_mission_config_with_budget(args)
    if args.no_occlusion:
        config = config.replace(sensor=config.sensor.replace(occlusion=False))
    options = parse_options(args.planner_option)
    if args.path is not None:
        if args.planner != "waypoints":
            raise ConfigError("--path is only used by --planner waypoints")
        options["path"] = str(args.path)
    if args.checkpoint is not None:
        if args.planner != "rl":
            raise ConfigError("--checkpoint is only used by --planner rl")
        options["checkpoint"] = str(args.checkpoint)
    if args.camera_frames and config.sensor.model != "rendered":
        raise ConfigError("--camera-frames needs --set sensor.model=rendered")
    planner = make_planner(args.planner, options)
    scenario = load_scenario(args.scenario, args.seed, config, args.scenario_file)
    if isinstance(planner, WaypointsPlanner):  # the path must lie in this world's box
        planner.check_workspace(scenario.workspace)
    world = World(scenario)
    out: Path = args.out
    created = not path_exists(out)
    # a folder that cannot be written or holds other outputs fails now, not after the flight
    claim_out_dir(out, "mission")
    check_output_names(out)
    busy = f"another mission is running in {out}; wait for it or use another --out"
    with exclusive_folder(out, busy):
        try:
            return _fly_and_write(args, config, options, planner, scenario, world, out)
        except BaseException:
            if created:  # leave nothing behind for a mission that did not finish
                discard_new_folder(out)
            raise


def check_output_names(out: Path) -> None:
    """OutputError naming the first output name (:data:`~ipp3d.cli.common.MISSION_FILES`)
    taken in ``out`` by something that is not a file (a folder, say), which the mission
    could neither replace nor remove: checked before it flies."""
    for name in MISSION_FILES:
        target = out / name
        if path_exists(target) and not target.is_file():
            raise OutputError(
                f"--out {out}: {target} is not a file (a folder?); move it away or use "
                "another --out"
            )


def _fly_and_write(
    args: argparse.Namespace,
    config: MissionConfig,
    options: dict[str, Any],
    planner: Planner,
    scenario: Scenario,
    world: World,
    out: Path,
) -> int:
    """Fly the mission and replace ``out``'s outputs with its own (under the lock)."""
    remove_stale_temps(out, MISSION_FILES)  # left by a run killed while writing
    scenario_label = f"file:{args.scenario_file}" if args.scenario_file else args.scenario

    animator = None
    if args.gif:
        from ipp3d.viz.plot import MissionAnimator

        animator = MissionAnimator(
            world, title=f"{args.planner} on {scenario.name or scenario_label}"
        )

    record = None
    if args.html:
        from ipp3d.viz.html import MissionRecord

        record = MissionRecord(world)

    recorder = None
    if args.mcap:
        from ipp3d.online.simulated import simulated_flight_log

        flown = planner.mission_config(config)
        recorder = simulated_flight_log(
            out / "mission.mcap", world, flown, args.planner, options, args.seed
        )

    bar = tqdm(
        total=round(config.budget, 3),
        desc=f"mission ({args.planner})",
        unit="budget",
        bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} [{elapsed}<{remaining}, {rate_fmt}]",
    )

    frames: list[tuple[int, Any]] = []

    def on_step(mission: Mission) -> None:
        if args.camera_frames:
            frame = getattr(mission.sensor, "last_frame", None)
            if frame is not None:
                frames.append((mission.steps, frame))
        bar.n = round(mission.budget_used, 3)
        bar.set_postfix(found=f"{mission.discovered_pct:.1f}%", refresh=False)
        bar.refresh()
        if animator is not None:
            animator.capture(mission)
        if record is not None:
            record.capture(mission)
        if recorder is not None:
            recorder.on_step(mission)

    try:
        sensor = None if recorder is None else recorder.sensor
        result = run_mission(world, planner, config, seed=args.seed, on_step=on_step, sensor=sensor)
    except BaseException:
        if recorder is not None:  # its temporary file must not outlive a failure
            recorder.log.abort()
        raise
    finally:
        bar.close()

    summary = result.summary(
        planner=args.planner,
        scenario=scenario_label,
        seed=args.seed,
        planner_options=recorded_options(args.planner, options),  # rl: its model
    )
    config = result.mission.config  # as flown (a global-graph planner switches the graph)

    from ipp3d.viz.plot import plot_mission

    title = f"{args.planner} on {scenario.name or scenario_label}"
    with writing_output(out):
        # The folder holds one run's files: the previous run's go first, its summary
        # before the rest, and this run's summary is written last. A run cut short
        # while writing leaves a folder without summary.json, never a mix of two runs.
        for name in (SUMMARY_FILE, *MISSION_FILES):
            (out / name).unlink(missing_ok=True)
        if recorder is not None:  # the flight log, recorded to a temporary file, goes in
            recorder.log.close()
        plot_mission(result, out / "mission.png", title=title)
        if animator is not None:
            animator.save_gif(out / "mission.gif")
        if frames:
            from ipp3d.viz.camera import save_frame_png

            for step, frame in frames:
                save_frame_png(frame, out / "camera" / f"step_{step:04d}.png", title=f"step {step}")
        if record is not None:
            from ipp3d.viz.html import write_mission_html

            write_mission_html(out / "mission.html", record, title=title)
        write_csv(out / "trajectory.csv", TRAJECTORY_COLUMNS, result.trajectory)
        scenario.save(out / "scenario.json")
        atomic_write_text(out / "config.yaml", yaml.safe_dump(config.to_dict(), sort_keys=False))
        write_json(out / SUMMARY_FILE, summary)
    print(
        f"{args.planner}: {summary['discovered_pct']:.1f}% of {summary['targets_total']} targets "
        f"found, budget {summary['budget_used']:.2f}/{summary['budget']:.2f}, "
        f"{summary['steps']} steps, {summary['collisions']} collisions, "
        f"replan {summary['replan_ms_median']:.2f} ms (median) -> {out}/"
    )
    return 0
