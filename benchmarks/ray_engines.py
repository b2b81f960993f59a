"""Ray engines for the rendered camera: Embree packets, embreex and Open3D.

Traces the same 128 x 128 camera rays (the rendered camera's pixel directions, up to its
range) from the poses of a greedy mission on random test worlds, through each engine on
one thread of one core, interleaved pose by pose so that all see the same machine
load. ``packets`` is the engine ipp3d uses (:mod:`ipp3d.sensing.embree`: Embree 4's
16-ray packets from a numba loop); ``embreex`` is embreex's own one-ray-per-call ``run``
on the same Embree library (the baseline of the ratios). Open3D
(``open3d.t.geometry.RaycastingScene``) is not a dependency of ipp3d: its rows appear
only where it can be imported (``pip install open3d``; its wheel is about 400 MB and
needs the system's libusb). The ratio is each engine's median time per image
over embreex's; both Embree engines must give the same hits.

    .venv/bin/python benchmarks/ray_engines.py [--worlds 2] [--budget 4] [--out bench/ray-engines]

Writes ``ray_engines.csv`` and ``ray_engines.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import os
import time
from importlib.metadata import version as package_version
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
from tqdm import tqdm

from ipp3d.io import atomic_write_text, write_csv
from ipp3d.mission import MissionConfig
from ipp3d.seeding import TEST_SEED0
from ipp3d.sensing.camera import SensorConfig
from ipp3d.sensing.embree import RayScene
from ipp3d.sensing.rendered import NO_RETURN, RenderedCamera
from ipp3d.sensing.rendered_config import RenderedConfig
from ipp3d.world import World, make_scenario
from render_speed import fly, pin_one_core  # the greedy mission and pinning of its sibling

IMAGE_SIDE = 128
"""Pixels per image side."""
REPEATS = 3
"""Times each pose's image is traced by each engine."""
COLUMNS = ("engine", "images", "rays_per_image", "median_ms", "ratio", "hit_fraction")


def open3d_scene(triangles: np.ndarray):
    """An Open3D raycasting scene of the triangles, or None without Open3D."""
    try:
        import open3d as o3d
    except ImportError:
        return None
    verts = np.ascontiguousarray(triangles.reshape(-1, 3), dtype=np.float32)
    faces = np.arange(len(verts), dtype=np.uint32).reshape(-1, 3)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(faces))
    return scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=2)
    ap.add_argument("--budget", type=float, default=4.0)
    ap.add_argument("--out", type=Path, default=Path("bench/ray-engines"))
    args = ap.parse_args()
    pin_one_core()

    sensor = SensorConfig(
        model="rendered", rendered=RenderedConfig(width=IMAGE_SIDE, height=IMAGE_SIDE)
    )
    engines = ("packets", "embreex", "open3d")
    times: dict[str, list[float]] = {engine: [] for engine in engines}
    hits: dict[str, list[float]] = {engine: [] for engine in engines}
    have_open3d = False
    for w in tqdm(range(args.worlds), desc="worlds", unit="world"):
        world = World(make_scenario("random", TEST_SEED0 + w))
        camera = RenderedCamera(sensor, world)
        mesh = camera.mesh
        embree = {
            engine: RayScene(mesh.vertices, mesh.faces, mesh.instance, engine)
            for engine in ("packets", "embreex")
        }
        o3d_scene = open3d_scene(mesh.triangles)
        have_open3d = o3d_scene is not None
        for pose in fly(world, MissionConfig(budget=args.budget), w)[0].observation_poses:
            dirs = camera.directions(pose.yaw)
            origins = np.empty_like(dirs)
            origins[:] = (pose.x, pose.y, pose.z)
            rays = np.hstack([origins, dirs])  # Open3D's rays
            for _ in range(REPEATS):
                labels = {}
                for engine, scene in embree.items():
                    t0 = time.perf_counter()
                    _, labels[engine] = scene.cast(pose.position, dirs, sensor.max_range, NO_RETURN)
                    times[engine].append(time.perf_counter() - t0)
                    hits[engine].append(float(np.mean(labels[engine] != NO_RETURN)))
                if not np.array_equal(labels["packets"], labels["embreex"]):
                    raise SystemExit("the packet and embreex engines disagree on a pixel")
                if o3d_scene is None:
                    continue
                import open3d as o3d

                t0 = time.perf_counter()
                t_hit = o3d_scene.cast_rays(o3d.core.Tensor(rays), nthreads=1)["t_hit"].numpy()
                times["open3d"].append(time.perf_counter() - t0)
                hits["open3d"].append(float(np.mean(t_hit <= sensor.max_range)))

    base = float(np.median(times["embreex"]))
    records = []
    for engine in engines:
        if not times[engine]:
            continue
        ms = float(np.median(times[engine]))
        records.append(
            {
                "engine": engine,
                "images": len(times[engine]),
                "rays_per_image": IMAGE_SIDE * IMAGE_SIDE,
                "median_ms": round(1e3 * ms, 4),
                "ratio": round(ms / base, 3),
                "hit_fraction": round(float(np.mean(hits[engine])), 4),
            }
        )
    versions = f"embreex {package_version('embreex')}" + (
        f", open3d {package_version('open3d')}" if have_open3d else ""
    )
    load = " / ".join(f"{v:.1f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "-"
    lines = [
        f"# Ray engines ({IMAGE_SIDE}x{IMAGE_SIDE} camera rays, random worlds from "
        f"{TEST_SEED0}, one thread of one core)",
        "",
        f"Load average while measured (1/5/15 min): {load}."
        + ("" if have_open3d else " Open3D is not installed: the Embree engines only.")
        + f" Versions: {versions}.",
        "",
        "| engine | images | median ms per image | ratio | hit fraction |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in records:
        lines.append(
            f"| {r['engine']} | {r['images']} | {r['median_ms']:.3f} | {r['ratio']} "
            f"| {r['hit_fraction']} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    write_csv(args.out / "ray_engines.csv", COLUMNS, records)
    atomic_write_text(args.out / "ray_engines.md", text)


if __name__ == "__main__":
    main()
