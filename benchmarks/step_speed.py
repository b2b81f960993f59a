"""Per-step timing of a mission and the GP against scikit-learn, measured in one run.

Flies budget-10 greedy missions on random test worlds and reports the median time per
step of each part (sensor + fusion, GP update, graph construction, GP prediction on the
candidates, reward) and of a whole step (move, sense, fuse, GP, reward, new graph, greedy
decision). At every step it also refits scikit-learn's ``GaussianProcessRegressor`` on
the same training data and predicts on the same candidates, and prints the ratio.

    .venv/bin/python benchmarks/step_speed.py [--worlds 3] [--budget 10] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern

from ipp3d.belief.gp import embed_actions
from ipp3d.mission import Mission, MissionConfig
from ipp3d.planners import make_planner
from ipp3d.seeding import TEST_SEED0
from ipp3d.world import World, random_orchard


def sklearn_gp(config) -> GaussianProcessRegressor:
    """scikit-learn GP with the same fixed hyperparameters as ours."""
    kernel = ConstantKernel(config.prior_var, "fixed") * Matern(
        length_scale=config.length_scale, length_scale_bounds="fixed", nu=config.nu
    )
    return GaussianProcessRegressor(kernel, alpha=config.noise_var, optimizer=None)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=3)
    ap.add_argument("--budget", type=float, default=10.0)
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args()

    config = MissionConfig(budget=args.budget)
    parts = {k: [] for k in ("sense", "gp_update", "graph", "gp_predict", "reward")}
    whole, decide, ours_gp, sk_gp, max_err = [], [], [], [], 0.0
    # warm-up: compile the numba kernels outside the measurement
    Mission(World(random_orchard(0)), config, seed=0).step(0)
    for w in range(args.worlds):
        world = World(random_orchard(TEST_SEED0 + w))
        mission = Mission(world, config, seed=w)
        planner = make_planner("greedy")
        planner.reset(mission, np.random.default_rng(w))
        while not planner.finished(mission):
            t0 = time.perf_counter()
            node = planner.plan(mission)
            t1 = time.perf_counter()
            mission.step(node)
            t2 = time.perf_counter()
            decide.append(t1 - t0)
            whole.append(t2 - t0)
            timing = mission.last_timing
            for k in parts:
                parts[k].append(getattr(timing, k))
            ours_gp.append(timing.gp_update + timing.gp_predict)
            # scikit-learn: refit from scratch on the same data, predict the same nodes
            n = mission.graph.n_valid
            xs = embed_actions(mission.graph.poses[:n], config.gp.yaw_scale)
            s0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sk = sklearn_gp(config.gp).fit(mission.gp.train_x, mission.gp.train_y)
                mean, std = sk.predict(xs, return_std=True)
            sk_gp.append(time.perf_counter() - s0)
            max_err = max(
                max_err,
                float(np.abs(mean - mission.graph_mean[:n]).max()),
                float(np.abs(std**2 - mission.graph_var[:n]).max()),
            )

    def med_ms(v):
        return 1000.0 * float(np.median(v))

    rows = {k: med_ms(v) for k, v in parts.items()}
    rows["planner decision (greedy)"] = med_ms(decide)
    rows["whole step"] = med_ms(whole)
    ratio = float(np.median(sk_gp) / np.median(ours_gp))
    print(f"{len(whole)} steps over {args.worlds} budget-{args.budget:g} greedy missions\n")
    print("| part | median ms/step |\n|---|---:|")
    for k, v in rows.items():
        print(f"| {k} | {v:.3f} |")
    print(f"\nGP update+predict (ours): {med_ms(ours_gp):.3f} ms")
    print(f"scikit-learn refit+predict: {med_ms(sk_gp):.3f} ms")
    print(f"speed-up vs scikit-learn: {ratio:.1f}x  (max |mean|,|var| diff {max_err:.2e})")
    print(f"whole step target <= 5 ms: {'met' if rows['whole step'] <= 5.0 else 'NOT met'}")
    if args.json:
        data = {
            "steps": len(whole),
            "median_ms": rows,
            "gp_ours_ms": med_ms(ours_gp),
            "gp_sklearn_ms": med_ms(sk_gp),
            "sklearn_ratio": ratio,
            "max_mean_diff": max_err,
        }
        Path(args.json).write_text(json.dumps(data, indent=2) + "\n")


if __name__ == "__main__":
    main()
