"""``ipp3d validate``: score a training run's snapshots on validation worlds and select one.

The protocol and the selection rule are those of :mod:`ipp3d.evaluation.validate`; the
defaults reproduce the shipped policy's validation record (worlds 2000–2009 for every
snapshot, the best five and the last also on 2010–2029, the best mean over 2000–2029).
``--scenario`` and ``--planner-option`` validate on another world family or with ``rl``
planner options; a metric family needs its own ``--budget`` and mission config.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ipp3d.cli.common import (
    add_config_args,
    add_scenario_arg,
    claim_out_dir,
    load_mission_config,
    out_path,
    positive_float,
    positive_int,
    seed_int,
)
from ipp3d.cli.mission_cmd import parse_options
from ipp3d.evaluation.validate import (
    CONFIRM_WORLDS,
    SUMMARY_FILE,
    TABLE_FILE,
    TOP_CANDIDATES,
    VALIDATION_BUDGET,
    VALIDATION_WORLDS,
)
from ipp3d.io import writing_output
from ipp3d.seeding import HIGH_VALIDATION_SEED0, VALIDATION_SEED0, VALIDATION_SEEDS

EXIT_FAILED_MISSIONS = 1
"""Exit status when some missions failed (their scores are missing; rerun to retry)."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the command."""
    p = sub.add_parser(
        "validate",
        help="score a training run's snapshots on validation worlds, select one",
        description="Score every policy snapshot of RUN_DIR with the rl planner on validation "
        "worlds and select one; resumes RUN_DIR/validation/. The defaults are the unit-cube "
        "protocol (random worlds, budget 10); a metric world family needs its own budget and "
        "mission config, e.g. --scenario orchard-block --budget 400 --config "
        "configs/orchard-block.yaml.",
    )
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="training run folder")
    add_scenario_arg(p)
    p.add_argument(
        "--worlds",
        type=positive_int,
        default=VALIDATION_WORLDS,
        help=f"worlds of set A, scored on every snapshot (default {VALIDATION_WORLDS})",
    )
    p.add_argument(
        "--confirm-worlds",
        type=seed_int,
        default=CONFIRM_WORLDS,
        help=f"worlds of set B, right after A, for the candidates (default {CONFIRM_WORLDS})",
    )
    p.add_argument(
        "--top",
        type=positive_int,
        default=TOP_CANDIDATES,
        help=f"best snapshots on A also scored on B, with the last (default {TOP_CANDIDATES})",
    )
    p.add_argument(
        "--seed0",
        type=seed_int,
        default=VALIDATION_SEED0,
        help=f"first validation world (default {VALIDATION_SEED0}; {VALIDATION_SEEDS.start}–"
        f"{VALIDATION_SEEDS.stop - 1} or >= {HIGH_VALIDATION_SEED0})",
    )
    p.add_argument("--trials", type=positive_int, default=1, help="trials per world")
    p.add_argument(
        "--budget",
        type=positive_float,
        default=VALIDATION_BUDGET,
        help=f"mission budget (default {VALIDATION_BUDGET:g}, the unit-cube protocol's; it "
        "replaces the config's budget): a metric family needs its own, e.g. --budget 400 "
        "--config configs/orchard-block.yaml for orchard-block",
    )
    p.add_argument(
        "--planner-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="rl planner config field every snapshot flies with, e.g. budget_horizon=125 "
        "(repeatable; not checkpoint: that is each snapshot)",
    )
    p.add_argument(
        "--every",
        type=positive_int,
        default=1,
        help="score only every N-th snapshot (in update order) and the last (default 1: all)",
    )
    p.add_argument(
        "--workers", type=positive_int, default=os.cpu_count() or 1, help="local processes"
    )
    p.add_argument(
        "--select-to",
        type=out_path,
        metavar="DIR",
        help="copy the selected snapshot to DIR/policy.safetensors, with the run's config, "
        "metrics, curve and validation record",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    add_config_args(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Score (or resume scoring), write the summary, print the selection."""
    from ipp3d.evaluation.validate import ValidationProtocol, copy_selected, validate_run

    protocol = ValidationProtocol(
        worlds=args.worlds,
        confirm_worlds=args.confirm_worlds,
        top=args.top,
        seed0=args.seed0,
        trials=args.trials,
        budget=args.budget,
        config=load_mission_config(args),
        scenario=args.scenario,
        options=parse_options(args.planner_option),
    )
    if args.select_to is not None:  # checked now, not after the whole validation
        claim_out_dir(args.select_to, "validate", flag="--select-to")
    result = validate_run(
        args.run_dir,
        protocol,
        workers=args.workers,
        progress=not args.no_progress,
        every=args.every,
    )
    print((args.run_dir / TABLE_FILE).read_text(), end="")
    print(f"results in {args.run_dir}/ ({SUMMARY_FILE}, {TABLE_FILE}, validation/)")
    sel = result.selected
    print(f"selected: {sel.snapshot.path} (update {sel.snapshot.update})")
    if result.failures:
        sys.stderr.write(
            f"ipp3d validate: {len(result.failures)} missions failed, first: "
            f"{result.failures[0]}; rerun to retry them\n"
        )
        return EXIT_FAILED_MISSIONS
    if args.select_to is not None:
        with writing_output(args.select_to, flag="--select-to"):
            target = copy_selected(result, args.select_to, args.run_dir)
        print(f"copied to {target}")
    return 0
