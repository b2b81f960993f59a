"""The rendered camera on scenes with known answers: depth against analytic distances,
occlusion by a leaf cluster, log-odds fusion, and the noise models' stated rates."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("trimesh")
pytest.importorskip("embreex")

from ipp3d.belief.logodds import LogOddsConfig, LogOddsGrid, logit
from ipp3d.belief.occupancy import BeliefMap
from ipp3d.errors import ConfigError
from ipp3d.mission.localisation import LocalisationConfig, PoseDrift
from ipp3d.sensing.camera import SensorConfig
from ipp3d.sensing.models import make_sensor
from ipp3d.sensing.rendered import NO_RETURN, RenderedCamera
from ipp3d.sensing.rendered_config import PerceptionNoiseConfig, RenderedConfig
from ipp3d.world.meshes import NOT_A_TARGET, MeshConfig, scene_mesh
from ipp3d.world.pose import Pose
from ipp3d.world.scenario import Crown, Obstacle, Scenario
from ipp3d.world.voxels import FREE, OCCUPIED, UNKNOWN
from ipp3d.world.world import World

RES = 20
"""Grid of the test scenes: 0.05-unit voxels (2.5 m at the default 50 m per unit)."""
M_PER_UNIT = 50.0
"""Metres per unit of the test scenes (they carry no metric_scale)."""
WALL_X = 0.625
"""Front face of the wall scene's box (the middle of voxel 12 along x)."""


def scene(obstacles=(), crowns=(), targets=(), start=(0.1, 0.525, 0.525, 0.0)) -> World:
    return World(
        Scenario(
            resolution=RES,
            expected_targets=max(len(targets), 1),
            start=Pose(*start),
            obstacles=tuple(obstacles),
            crowns=tuple(crowns),
            targets=np.array(targets, dtype=float).reshape(-1, 3),
        )
    )


def camera(world: World, size: int = 33, rng_seed: int | None = None, **sensor) -> RenderedCamera:
    noise = PerceptionNoiseConfig(**sensor.pop("noise", {}))
    rendered = RenderedConfig(width=size, height=size, **sensor.pop("rendered", {}))
    config = SensorConfig(model="rendered", max_range=0.8, rendered=rendered, noise=noise, **sensor)
    rng = None if rng_seed is None else np.random.default_rng(rng_seed)
    cam = make_sensor(config, world, rng)
    assert isinstance(cam, RenderedCamera)
    return cam


def wall() -> Obstacle:
    return Obstacle((WALL_X, -1.0, -1.0), (0.7, 2.0, 2.0))  # wider than any view of it


# -- geometry -----------------------------------------------------------------------------
def test_depth_of_a_plane_matches_the_analytic_distance() -> None:
    cam = camera(scene([wall()]))
    pose = Pose(0.1, 0.525, 0.525, 0.0)
    ranges, instance, dirs = cam.render(pose)
    hit = np.isfinite(ranges)
    expected = (WALL_X - pose.x) / dirs[:, 0].astype(np.float64)
    in_range = expected <= 0.8
    assert np.array_equal(hit, in_range)
    np.testing.assert_allclose(ranges[hit], expected[hit], rtol=1e-5)
    assert np.all(instance[hit] == NOT_A_TARGET)
    assert np.all(instance[~hit] == NO_RETURN)
    centre = (33 // 2) * 33 + 33 // 2  # the odd image's centre pixel looks straight ahead
    assert ranges[centre] == pytest.approx(WALL_X - pose.x, rel=1e-6)
    frame = cam.observe(pose, BeliefMap(RES).labels) and cam.last_frame
    assert frame is not None
    assert frame.range_m[16, 16] == pytest.approx((WALL_X - pose.x) * M_PER_UNIT, rel=1e-5)


def test_depth_of_a_sphere_matches_its_near_side() -> None:
    apple = (0.525, 0.525, 0.525)
    world = scene(targets=[apple])
    cam = camera(world, rendered={"mesh": MeshConfig(apple_subdivisions=3)})
    pose = Pose(0.225, 0.525, 0.525, 0.0)
    ranges, instance, _ = cam.render(pose)
    r = cam.mesh.apple_radius
    centre = (33 // 2) * 33 + 33 // 2
    assert instance[centre] == 0
    assert ranges[centre] == pytest.approx(0.3 - r, abs=0.01 * r)
    # the pixels the sphere covers: close to its solid angle over a pixel's
    fine = camera(world, size=128)
    covered = np.count_nonzero(fine.render(pose)[1] == 0)
    assert covered == pytest.approx(fine.expected_pixels(np.array([apple]), pose)[0], rel=0.1)


HIDDEN_APPLE = (0.675, 0.525, 0.525)
"""Just outside the crown of :func:`hidden_scene`, on its +x side."""


def hidden_scene() -> World:
    return scene(crowns=[Crown((0.5, 0.5, 0.5), (0.15, 0.15, 0.15))], targets=[HIDDEN_APPLE])


def test_apple_behind_a_leaf_cluster_is_seen_from_one_side_only() -> None:
    world = hidden_scene()
    cam = camera(world, size=64)
    belief = BeliefMap(RES).labels
    behind = cam.observe(Pose(0.1, 0.525, 0.525, 0.0), belief)
    frame = cam.last_frame
    assert frame is not None
    assert not np.any(frame.instance == 0)
    assert np.any(frame.instance == NOT_A_TARGET)  # it sees the leaves in front
    assert behind.visible.size == 0
    assert behind.n_detections == 0
    front = cam.observe(Pose(0.9, 0.525, 0.525, math.pi), belief)
    assert front.visible.tolist() == [0]
    assert front.n_detections == 1
    assert front.detections is not None
    gap_m = np.linalg.norm((front.detections[0] - HIDDEN_APPLE) * M_PER_UNIT)
    assert gap_m <= cam.mesh.apple_radius * M_PER_UNIT  # on the apple's visible surface


def test_crown_is_clusters_with_gaps() -> None:
    mesh = scene_mesh(hidden_scene().scenario)
    crown_tris = int(np.count_nonzero(mesh.instance == NOT_A_TARGET))
    cfg = MeshConfig()
    assert crown_tris == (cfg.leaf_clusters + 1) * 320
    # a ray through the shell between clusters enters the crown deeper than its surface
    cam = camera(hidden_scene(), size=64)
    ranges, instance, _ = cam.render(Pose(0.1, 0.525, 0.525, 0.0))
    leaves = instance == NOT_A_TARGET
    depth = ranges[leaves]
    assert depth.max() - depth.min() > 0.05  # not one smooth ellipsoid


def test_min_pixels_decides_detection() -> None:
    world = scene(targets=[(0.525, 0.525, 0.525)])
    pose = Pose(0.225, 0.525, 0.525, 0.0)
    n_px = int(np.count_nonzero(camera(world).render(pose)[1] == 0))
    seen = camera(world, rendered={"min_pixels": n_px}).observe(pose, BeliefMap(RES).labels)
    unseen = camera(world, rendered={"min_pixels": n_px + 1}).observe(pose, BeliefMap(RES).labels)
    assert seen.visible.tolist() == [0]
    assert unseen.visible.size == 0


def test_belief_comes_from_the_depth_image() -> None:
    cam = camera(scene([wall()]))
    belief = BeliefMap(RES).labels
    cam.observe(Pose(0.1, 0.525, 0.525, 0.0), belief)
    row = belief[:, 10, 10]
    assert np.all(row[2:12] == FREE)  # camera voxel up to the wall
    assert row[12] == OCCUPIED  # the wall's face
    assert np.all(row[13:] == UNKNOWN)  # behind it: never seen
    assert np.all(belief[:2] == UNKNOWN)  # behind the camera


# -- log-odds -----------------------------------------------------------------------------
def test_logodds_hits_misses_and_clamping() -> None:
    cfg = LogOddsConfig()
    grid = LogOddsGrid(10, cfg)
    belief = np.zeros((10, 10, 10), dtype=np.uint8)
    origin = np.array([0.05, 0.55, 0.55])
    dirs = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    ranges = np.array([0.5, 0.3])  # the second ray passes voxel 3 and ends in voxel 3
    grid.integrate(origin, dirs, ranges, 0.9, belief)
    lo = grid.logodds[:, 5, 5]
    # one update per voxel per scan; voxel 3 holds a return, so it is a hit
    np.testing.assert_allclose(lo[[0, 1, 2, 4]], logit(cfg.miss_prob), rtol=1e-6)
    assert lo[3] == pytest.approx(logit(cfg.hit_prob), rel=1e-6)
    assert lo[5] == pytest.approx(logit(cfg.hit_prob), rel=1e-6)
    assert np.all(lo[6:] == 0)
    assert not grid.observed[6:, 5, 5].any()
    assert belief[5, 5, 5] == OCCUPIED
    assert belief[0, 5, 5] == FREE
    assert belief[7, 5, 5] == UNKNOWN
    for _ in range(30):
        grid.integrate(origin, dirs[:1], ranges[:1], 0.9, belief)
    assert lo[5] == pytest.approx(logit(cfg.clamp_max), rel=1e-5)
    assert lo[0] == pytest.approx(logit(cfg.clamp_min), rel=1e-5)
    # a surface that went away: misses bring the voxel back to FREE
    for _ in range(30):
        grid.integrate(origin, dirs[:1], np.array([np.inf]), 0.9, belief)
    assert belief[5, 5, 5] == FREE
    assert belief[8, 5, 5] == FREE


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_rays_ending_in_one_voxel_beyond_the_edge_are_traced_once() -> None:
    # origin in voxel (9, 5, 5) of a 10-grid; both rays end in voxel (12, 6, 5), beyond
    # the +x edge, but only the steeper one crosses voxel (9, 6, 5) inside the grid
    origin = np.array([0.95, 0.59, 0.55])
    shallow = _unit([0.3, 0.02, 0.0])  # crosses y = 0.6 outside the grid
    steep = _unit([0.3, 0.10, 0.0])  # crosses y = 0.6 at x = 0.98, inside
    max_range = 0.32
    ends = origin + np.stack([shallow, steep]) * max_range
    assert [tuple(np.floor(e * 10).astype(int)) for e in ends] == [(12, 6, 5)] * 2
    for order, crossed in (([0, 1], False), ([1, 0], True)):
        grid = LogOddsGrid(10)
        belief = np.zeros((10, 10, 10), dtype=np.uint8)
        dirs = np.stack([shallow, steep])[order]
        grid.integrate(origin, dirs, np.full(2, np.inf), max_range, belief)
        assert grid.observed[9, 5, 5]
        assert grid.observed[9, 6, 5] == crossed  # the first ray of the end voxel decides


def test_every_distinct_end_voxel_beyond_the_edge_is_traced() -> None:
    # a fan of rays leaving the grid, each ending in its own outside voxel (enough of them
    # to fill the hash table's probes): one scan marks what the rays mark one by one
    origin = np.array([0.97, 0.5, 0.5])
    rng = np.random.default_rng(5)
    dirs = _unit(np.column_stack([np.ones(600), rng.uniform(-3, 3, (600, 2))]))
    max_range = 0.45
    ends = np.floor((origin + dirs * max_range) * 20).astype(int)
    _, first = np.unique(ends, axis=0, return_index=True)
    dirs = dirs[np.sort(first)]
    assert len(dirs) > 200
    assert ((ends < 0) | (ends >= 20)).any(axis=1).all()
    together = LogOddsGrid(20)
    together.integrate(origin, dirs, np.full(len(dirs), np.inf), max_range, BeliefMap(20).labels)
    alone = np.zeros((20, 20, 20), dtype=bool)
    for d in dirs:
        one = LogOddsGrid(20)
        one.integrate(origin, d[None], np.array([np.inf]), max_range, BeliefMap(20).labels)
        alone |= one.observed
    np.testing.assert_array_equal(together.observed, alone)


# -- noise: the stated rates ---------------------------------------------------------------
def test_false_detections_per_image_follow_the_poisson_rate() -> None:
    rate, n = 2.0, 300
    cam = camera(scene([wall()]), size=16, rng_seed=7, noise={"false_per_image": rate})
    belief = BeliefMap(RES).labels
    counts = [cam.observe(Pose(0.1, 0.525, 0.525, 0.0), belief) for _ in range(n)]
    per_image = np.array([r.n_detections for r in counts])
    assert all(r.false_detections == r.n_detections and r.visible.size == 0 for r in counts)
    assert per_image.mean() == pytest.approx(rate, abs=4 * math.sqrt(rate / n))
    assert per_image.var() == pytest.approx(rate, rel=0.3)  # Poisson: variance = mean
    assert cam.false_detections == per_image.sum()


def test_miss_rate_grows_with_distance_as_stated() -> None:
    apple = (0.525, 0.525, 0.525)
    world = scene(targets=[apple])
    base, per_m, n = 0.1, 0.02, 1000
    for x in (0.325, 0.125):
        cam = camera(world, size=64, rng_seed=3, noise={"miss_base": base, "miss_per_m": per_m})
        pose = Pose(x, 0.525, 0.525, 0.0)
        seen = sum(cam.observe(pose, BeliefMap(RES).labels).visible.size for _ in range(n))
        r = cam.mesh.apple_radius
        d_m = (0.525 - x - r / 2) * M_PER_UNIT  # the centroid of the visible cap
        p = base + per_m * d_m
        assert 1 - seen / n == pytest.approx(p, abs=4 * math.sqrt(p * (1 - p) / n) + 0.01)
        assert cam.missed == n - seen


def test_miss_rate_grows_with_occlusion() -> None:
    apple = (0.525, 0.525, 0.525)
    screen = Obstacle((0.45, 0.0, 0.0), (0.46, 0.525, 1.0))  # hides the apple's -y half
    pose = Pose(0.325, 0.525, 0.525, 0.0)
    rates = []
    for obstacles in ((), (screen,)):
        cam = camera(scene(obstacles, targets=[apple]), size=64, rng_seed=5,
                     noise={"miss_occluded": 1.0})  # fmt: skip
        n = 400
        seen = sum(cam.observe(pose, BeliefMap(RES).labels).visible.size for _ in range(n))
        rates.append(1 - seen / n)
    clear, half = rates
    assert clear < 0.15  # unhidden: occluded fraction ~ 0 (pixel discretisation)
    assert 0.35 < half < 0.65  # half hidden: about half the time


def test_depth_noise_has_the_stated_sigma() -> None:
    s0, k = 0.05, 0.002
    world = scene([wall()])
    clean = camera(world, size=16)
    noisy = camera(world, size=16, rng_seed=11, noise={"depth_sigma0_m": s0, "depth_k_per_m": k})
    pose = Pose(0.1, 0.525, 0.525, 0.0)
    clean.observe(pose, BeliefMap(RES).labels)
    truth = clean.last_frame.range_m  # type: ignore[union-attr]
    z = []
    for _ in range(40):
        noisy.observe(pose, BeliefMap(RES).labels)
        measured = noisy.last_frame.range_m  # type: ignore[union-attr]
        ok = np.isfinite(truth)
        z.append((measured[ok] - truth[ok]) / (s0 + k * truth[ok] ** 2))
    z = np.concatenate(z)
    assert abs(z.mean()) < 0.05
    assert z.std() == pytest.approx(1.0, rel=0.05)


def test_detection_position_error_has_the_stated_sigma() -> None:
    sigma, n = 0.5, 600
    world = scene(targets=[(0.525, 0.525, 0.525)])
    pose = Pose(0.325, 0.525, 0.525, 0.0)
    ref = camera(world).observe(pose, BeliefMap(RES).labels).detections
    cam = camera(world, rng_seed=13, rendered={"match_radius_m": 10.0},
                 noise={"position_sigma_m": sigma})  # fmt: skip
    errors = np.array(
        [cam.observe(pose, BeliefMap(RES).labels).detections[0] - ref[0] for _ in range(n)]
    )
    std_m = errors.std(axis=0) * M_PER_UNIT
    np.testing.assert_allclose(std_m, sigma, rtol=0.1)


def test_a_detection_far_from_every_apple_is_false() -> None:
    world = scene(targets=[(0.525, 0.525, 0.525)])
    pose = Pose(0.325, 0.525, 0.525, 0.0)
    cam = camera(world, rng_seed=2, rendered={"match_radius_m": 0.01},
                 noise={"position_sigma_m": 5.0})  # fmt: skip
    reading = cam.observe(pose, BeliefMap(RES).labels)
    assert reading.n_detections == 1
    assert reading.false_detections == 1
    assert reading.visible.size == 0  # never counted as found


def test_drift_grows_with_the_square_root_of_distance() -> None:
    cfg = LocalisationConfig(position_sigma_m=0.05, yaw_sigma_rad=0.004)
    scale = np.array([95.0, 95.0, 18.0])
    rng = np.random.default_rng(17)
    n, legs, leg_m = 2000, 10, 10.0
    offsets, yaws = [], []
    for _ in range(n):
        drift = PoseDrift(cfg, scale, rng)
        for _ in range(legs):
            drift.fly(np.array([leg_m / scale[0], 0.0, 0.0]))
        drift.fly(np.zeros(3))  # a turn in place adds no drift
        offsets.append(drift.offset * scale)
        yaws.append(drift.yaw_offset)
        assert drift.flown_m == pytest.approx(legs * leg_m)
    flown = legs * leg_m
    np.testing.assert_allclose(np.std(offsets, axis=0), cfg.position_sigma_m * math.sqrt(flown),
                               rtol=0.06)  # fmt: skip
    assert np.std(yaws) == pytest.approx(cfg.yaw_sigma_rad * math.sqrt(flown), rel=0.06)


# -- configuration -------------------------------------------------------------------------
def test_noise_needs_the_rendered_model_and_a_generator() -> None:
    with pytest.raises(ConfigError, match="noise"):
        SensorConfig(noise=PerceptionNoiseConfig(miss_base=0.1))
    with pytest.raises(ConfigError, match="Generator"):
        make_sensor(
            SensorConfig(model="rendered", noise=PerceptionNoiseConfig(miss_base=0.1)),
            scene([wall()]),
        )
    with pytest.raises(ConfigError, match=">= 0"):
        PerceptionNoiseConfig(false_per_image=-1.0)
    with pytest.raises(ConfigError, match="shell_fraction"):
        MeshConfig(shell_fraction=0.9, cluster_fraction=0.3)
