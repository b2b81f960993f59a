"""``ipp3d train``: train the dynamic-graph policy with PPO, resumably."""

from __future__ import annotations

import argparse
import collections
from pathlib import Path

from ipp3d.cli.common import add_override_arg, positive_int, seed_int
from ipp3d.errors import ConfigError

RECENT_UPDATES = 10
"""Updates averaged for the progress bar's recent % discovered."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the command."""
    p = sub.add_parser("train", help="train the rl planner's policy with PPO")
    p.add_argument("--config", type=Path, help="training config YAML (configs/dynamic-k20.yaml)")
    p.add_argument("--out", type=Path, required=True, help="run folder, e.g. runs/dynamic-k20")
    p.add_argument("--workers", type=seed_int, help="rollout workers (overrides the config)")
    p.add_argument("--ray-address", help="run rollouts as Ray actors on this cluster ('auto' ok)")
    p.add_argument("--resume", action="store_true", help="continue from <out>/checkpoint")
    p.add_argument("--total-steps", type=positive_int, help="env interactions to train for")
    add_override_arg(p, example="ppo.lr=3e-4")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Load and check the config, then train with a progress bar."""
    from tqdm import tqdm

    from ipp3d.policy.ppo import TrainConfig, Trainer, train

    config = TrainConfig.from_yaml(args.config) if args.config else TrainConfig()
    config = config.with_overrides(args.overrides)
    if args.total_steps is not None:
        config = config.replace(total_steps=args.total_steps)
    ckpt = args.out / "checkpoint"
    if args.resume and not ckpt.is_dir():
        raise ConfigError(f"--resume: no checkpoint folder {ckpt}")
    if not args.resume and (ckpt / "policy.safetensors").exists():
        raise ConfigError(f"{args.out} already holds a run; pass --resume or another --out")

    if not args.resume and config.imitation.episodes > 0:
        print(
            f"warm start: cloning greedy on {config.imitation.episodes} missions "
            f"({config.imitation.epochs} epochs) before PPO"
        )
    bar = tqdm(total=config.total_steps, desc="train", unit="step", dynamic_ncols=True)
    recent: collections.deque[float] = collections.deque(maxlen=RECENT_UPDATES)

    def on_update(trainer: Trainer, row: dict[str, float]) -> None:
        steps = min(int(row["env_steps"]), config.total_steps)
        if not recent:
            # Rate and ETA count from the first update of this process: steps restored by
            # --resume and the time of the warm start would otherwise inflate or skew them.
            bar.reset(total=config.total_steps)
            bar.initial = steps
        recent.append(row["discovered_pct_mean"])
        bar.n = steps
        bar.set_postfix(
            upd=int(row["update"]),
            found=f"{sum(recent) / len(recent):.1f}%",
            ret=f"{row['return_mean']:.2f}",
            refresh=False,
        )
        bar.refresh()

    try:
        trainer = train(
            config,
            args.out,
            resume=args.resume,
            workers=args.workers,
            ray_address=args.ray_address,
            on_update=on_update,
        )
    finally:
        bar.close()
    print(
        f"trained {trainer.env_steps} env steps in {trainer.update_count} updates "
        f"({trainer.wall_s:.0f} s) -> {ckpt}/"
    )
    return 0
