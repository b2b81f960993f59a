"""Speed of the rendered camera: one image, and a noisy mission step against the voxel camera.

1. *One image*: a 128 x 128 rendered shot with apple detection and log-odds fusion into
   the belief (:meth:`RenderedCamera.observe`), on one core (the process is pinned to
   one CPU), from the poses a greedy mission flies. Goal: <= 5 ms. The parts (Embree
   render, fusion) are timed on their own too, and the render also with embreex's
   one-ray calls (the engine before packets; ratio against it).
2. *A mission step*: the same greedy missions flown with the voxel camera and with the
   rendered camera under the ``moderate`` perception noise and pose drift; the ratio of
   the median whole step (move, sense, fuse, GP, reward, new graph, decision), for each
   image size of ``--step-sides``. Goal: <= 3x. The missions are flown in ``--rounds``
   rounds, each round flying every camera on every world back to back, so that a change
   of machine load lands on both sides of a ratio; the table gives the pooled ratio, the
   range of the per-round ratios and a bootstrap 95 % interval over steps. The goal
   counts as met only when every round and the interval's upper end are within it.

    .venv/bin/python benchmarks/render_speed.py [--worlds 2] [--budget 4] [--rounds 3]
        [--scenario random|realistic-orchard] [--step-sides 128,96,64] [--out bench/render-speed]

Writes ``render_speed.csv`` and ``render_speed.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
from tqdm import tqdm

from ipp3d.belief.occupancy import BeliefMap
from ipp3d.io import atomic_write_text, write_csv
from ipp3d.mission import Mission, MissionConfig
from ipp3d.mission.localisation import LocalisationConfig
from ipp3d.planners import make_planner
from ipp3d.seeding import TEST_SEED0
from ipp3d.sensing.camera import SensorConfig
from ipp3d.sensing.embree import RayScene
from ipp3d.sensing.rendered import NO_RETURN, RenderedCamera
from ipp3d.sensing.rendered_config import NOISE_LEVELS, PerceptionNoiseConfig, RenderedConfig
from ipp3d.world import World, make_scenario

IMAGE_SIDE = 128
"""Pixels per image side of the timed shot."""
IMAGE_GOAL_MS = 5.0
STEP_GOAL_RATIO = 3.0
MODERATE_DRIFT = LocalisationConfig(position_sigma_m=0.05, yaw_sigma_rad=0.005)
"""The pose drift flown with the moderate perception noise."""
BOOTSTRAP = 2000
"""Bootstrap resamples of the step-ratio interval."""
COLUMNS = (
    "measure", "scenario", "n", "median_ms", "ratio", "round_min", "round_max", "ci_low",
    "ci_high", "goal", "met",
)  # fmt: skip


def ratio_interval(
    num: list[float], den: list[float], rng: np.random.Generator
) -> tuple[float, float]:
    """Bootstrap 95 % interval of ``median(num) / median(den)`` (steps resampled)."""
    a, b = np.asarray(num), np.asarray(den)
    ratios = np.median(rng.choice(a, (BOOTSTRAP, a.size)), axis=1) / np.median(
        rng.choice(b, (BOOTSTRAP, b.size)), axis=1
    )
    low, high = np.quantile(ratios, [0.025, 0.975])
    return float(low), float(high)


def pin_one_core() -> None:
    """Run on one CPU (where the OS allows it), so the figures are single-core ones."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def fly(world: World, config: MissionConfig, seed: int) -> tuple[Mission, list[float]]:
    """A greedy mission; the wall-clock seconds of each whole step."""
    mission = Mission(world, config, seed=seed)
    planner = make_planner("greedy")
    planner.reset(mission, np.random.default_rng(seed))
    steps: list[float] = []
    while not planner.finished(mission):
        t0 = time.perf_counter()
        mission.step(planner.plan(mission))
        steps.append(time.perf_counter() - t0)
    return mission, steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=2)
    ap.add_argument("--budget", type=float, default=4.0)
    ap.add_argument("--rounds", type=int, default=3, help="rounds of the step missions")
    ap.add_argument("--scenario", default="random", choices=["random", "realistic-orchard"])
    ap.add_argument("--step-sides", default="128,96,64", help="image sides of the step rows")
    ap.add_argument("--out", type=Path, default=Path("bench/render-speed"))
    args = ap.parse_args()
    pin_one_core()

    voxel = MissionConfig(budget=args.budget)
    rendered_sensor = SensorConfig(
        model="rendered", rendered=RenderedConfig(width=IMAGE_SIDE, height=IMAGE_SIDE)
    )
    sides = [int(v) for v in args.step_sides.split(",")]
    moderate = PerceptionNoiseConfig(**NOISE_LEVELS["moderate"])
    noisy = {
        side: voxel.replace(
            sensor=rendered_sensor.replace(
                noise=moderate, rendered=RenderedConfig(width=side, height=side)
            ),
            localisation=MODERATE_DRIFT,
        )
        for side in sides
    }
    worlds = [World(make_scenario(args.scenario, TEST_SEED0 + w)) for w in range(args.worlds)]
    # warm-up: compile the numba kernels outside the measurement
    fly(worlds[0], voxel.replace(budget=0.5), 0)
    fly(worlds[0], noisy[sides[0]].replace(budget=0.5), 0)

    shot_ms, render_ms, embreex_ms, fuse_ms = [], [], [], []
    for world in tqdm(worlds, desc="shots", unit="world"):
        mission, _ = fly(world, voxel, 0)
        camera = RenderedCamera(rendered_sensor, world)
        mesh = camera.mesh
        embreex = RayScene(mesh.vertices, mesh.faces, mesh.instance, "embreex")
        belief = BeliefMap(world.resolution).labels
        for pose in mission.observation_poses:
            t0 = time.perf_counter()
            camera.observe(pose, belief)
            t1 = time.perf_counter()
            ranges, _, dirs = camera.render(pose)
            t2 = time.perf_counter()
            camera.grid.integrate(pose.position, dirs, ranges, rendered_sensor.max_range, belief)
            t3 = time.perf_counter()
            embreex.cast(pose.position, dirs, rendered_sensor.max_range, NO_RETURN)
            t4 = time.perf_counter()
            shot_ms.append(1e3 * (t1 - t0))
            render_ms.append(1e3 * (t2 - t1))
            fuse_ms.append(1e3 * (t3 - t2))
            embreex_ms.append(1e3 * (t4 - t3))

    voxel_steps: list[float] = []
    noisy_steps: dict[int, list[float]] = {side: [] for side in sides}
    round_ratios: dict[int, list[float]] = {side: [] for side in sides}
    for _ in tqdm(range(args.rounds), desc="step rounds", unit="round"):
        voxel_round: list[float] = []
        noisy_round: dict[int, list[float]] = {side: [] for side in sides}
        for w, world in enumerate(worlds):
            voxel_round += fly(world, voxel, w)[1]
            for side in sides:
                noisy_round[side] += fly(world, noisy[side], w)[1]
        voxel_steps += voxel_round
        for side in sides:
            noisy_steps[side] += noisy_round[side]
            round_ratios[side].append(float(np.median(noisy_round[side]) / np.median(voxel_round)))

    load = " / ".join(f"{v:.1f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "-"
    shot = float(np.median(shot_ms))
    render = float(np.median(render_ms))
    step_v = 1e3 * float(np.median(voxel_steps))
    rng = np.random.default_rng(0)
    rows = [
        (f"{IMAGE_SIDE}x{IMAGE_SIDE} shot (render + detect + fuse)", len(shot_ms), shot, None,
         None, None, f"<= {IMAGE_GOAL_MS:g} ms", shot <= IMAGE_GOAL_MS),
        ("  Embree render alone (16-ray packets; same pose again, warm caches)",
         len(render_ms), render, render / float(np.median(embreex_ms)), None, None,
         "vs embreex", None),
        ("  Embree render with embreex's one-ray calls (same pose again)", len(embreex_ms),
         float(np.median(embreex_ms)), 1.0, None, None, "", None),
        ("  log-odds fusion alone (same pose again, warm caches)", len(fuse_ms),
         float(np.median(fuse_ms)), None, None, None, "", None),
        ("mission step, voxel camera", len(voxel_steps), step_v, 1.0, None, None, "baseline",
         None),
    ]  # fmt: skip
    for side in sides:
        step_n = 1e3 * float(np.median(noisy_steps[side]))
        ratio = step_n / step_v
        rounds = (min(round_ratios[side]), max(round_ratios[side]))
        ci = ratio_interval(noisy_steps[side], voxel_steps, rng)
        met = max(rounds[1], ci[1]) <= STEP_GOAL_RATIO
        rows.append((f"mission step, rendered {side}x{side} + moderate noise + drift",
                     len(noisy_steps[side]), step_n, ratio, rounds, ci,
                     f"<= {STEP_GOAL_RATIO:g}x", met))  # fmt: skip
    records = [
        {
            "measure": m.strip(),
            "scenario": args.scenario,
            "n": n,
            "median_ms": round(ms, 4),
            "ratio": "" if r is None else round(r, 3),
            "round_min": "" if rounds is None else round(rounds[0], 3),
            "round_max": "" if rounds is None else round(rounds[1], 3),
            "ci_low": "" if ci is None else round(ci[0], 3),
            "ci_high": "" if ci is None else round(ci[1], 3),
            "goal": goal,
            "met": "" if met is None else ("yes" if met else "no"),
        }
        for m, n, ms, r, rounds, ci, goal, met in rows
    ]
    lines = [
        f"# Rendered camera speed ({args.scenario}, {args.worlds} worlds from {TEST_SEED0}, "
        f"budget {args.budget:g}, {args.rounds} step rounds, one core)",
        "",
        f"Load average while measured (1/5/15 min): {load}; "
        f"{os.cpu_count()} CPUs. Figures from a busy machine are slower.",
        "",
        "| measure | n | median ms | ratio | rounds (min-max) | 95 % interval | goal | met |",
        "|---|---:|---:|---:|---|---|---|---|",
    ]
    for r in records:
        rounds = f"{r['round_min']}-{r['round_max']}" if r["round_min"] != "" else ""
        ci = f"[{r['ci_low']}, {r['ci_high']}]" if r["ci_low"] != "" else ""
        lines.append(
            f"| {r['measure']} | {r['n']} | {r['median_ms']:.3f} | {r['ratio']} | {rounds} "
            f"| {ci} | {r['goal']} | {r['met']} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    write_csv(args.out / "render_speed.csv", COLUMNS, records)
    atomic_write_text(args.out / "render_speed.md", text)


if __name__ == "__main__":
    main()
