"""The rendered camera, its log-odds map and the pose drift on metric workspaces: ranges
in metres, non-cubic grids indexed along each axis, and the drift kept in the box."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("trimesh")
pytest.importorskip("embreex")

from ipp3d.belief.logodds import LogOddsGrid
from ipp3d.belief.occupancy import BeliefMap
from ipp3d.errors import ConfigError
from ipp3d.mission import Mission, MissionConfig
from ipp3d.mission.localisation import MAX_EXTRA_CLEARANCE_VOXELS, LocalisationConfig, PoseDrift
from ipp3d.planners import make_planner
from ipp3d.sensing.camera import SensorConfig
from ipp3d.sensing.rendered import RenderedCamera
from ipp3d.sensing.rendered_config import RenderedConfig
from ipp3d.world import World, make_scenario
from ipp3d.world.metric import metres_per_unit
from ipp3d.world.pose import Pose
from ipp3d.world.scenario import Obstacle, Scenario
from ipp3d.world.voxels import FREE, OCCUPIED, UNKNOWN
from ipp3d.world.workspace import Workspace

VOXEL = 0.1
"""Voxel edge of the test box (metres)."""
EXTENT = (8.0, 3.0, 2.0)
"""The test box: 80 x 30 x 20 voxels."""
WALL_X = 5.05
"""Front face of the wall (the middle of voxel 50 along x)."""


def wall_world(targets: tuple[tuple[float, float, float], ...] = ()) -> World:
    return World(
        Scenario(
            resolution=None,
            workspace=Workspace.metric(EXTENT, VOXEL),
            expected_targets=max(len(targets), 1),
            start=Pose(1.05, 1.55, 1.05, 0.0),
            obstacles=(Obstacle((WALL_X, 0.0, 0.0), (5.5, 3.0, 2.0)),),
            targets=np.array(targets, dtype=float).reshape(-1, 3),
        )
    )


def camera(world: World, size: int = 33, max_range: float = 6.0) -> RenderedCamera:
    config = SensorConfig(
        model="rendered", max_range=max_range, rendered=RenderedConfig(width=size, height=size)
    )
    return RenderedCamera(config, world)


def test_a_metric_world_is_in_metres() -> None:
    world = wall_world()
    np.testing.assert_array_equal(metres_per_unit(world.scenario), np.ones(3))
    unit = World(make_scenario("random", 1000))
    assert metres_per_unit(unit.scenario)[0] > 1  # the unit cube keeps its stated scale


def test_depth_and_belief_on_a_non_cubic_grid() -> None:
    world = wall_world()
    cam = camera(world)
    pose = world.scenario.start
    belief = BeliefMap(world.workspace).labels
    assert belief.shape == (80, 30, 20)
    cam.observe(pose, belief)
    frame = cam.last_frame
    assert frame is not None
    centre = frame.range_m[16, 16]  # the optical axis: straight at the wall
    assert centre == pytest.approx(WALL_X - pose.x, abs=1e-4)
    row = belief[:, 15, 10]  # the voxel row of the optical axis
    assert np.all(row[11:50] == FREE)
    assert row[50] == OCCUPIED
    assert np.all(row[51:] == UNKNOWN)
    assert np.all(belief[:10] == UNKNOWN)  # behind the camera


def test_a_non_cubic_grid_maps_as_a_larger_one_does() -> None:
    """The same rays fused into a 20 x 10 x 5 grid and into a 20 x 20 x 20 one that
    contains it: every voxel of the small box gets the same log-odds and belief."""
    rng = np.random.default_rng(0)
    small = LogOddsGrid(Workspace.metric((2.0, 1.0, 0.5), VOXEL))
    large = LogOddsGrid(Workspace.metric((2.0, 2.0, 2.0), VOXEL))
    b_small = np.zeros(small.workspace.shape, dtype=np.uint8)
    b_large = np.zeros(large.workspace.shape, dtype=np.uint8)
    for _ in range(20):
        origin = rng.uniform((0.2, 0.2, 0.1), (1.8, 0.8, 0.4))
        dirs = rng.normal(size=(200, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        ranges = rng.uniform(0.0, 1.5, size=200)
        ranges[rng.random(200) < 0.2] = np.inf
        # keep the rays whose whole segment (to range or to the end) stays in the small box
        ends = origin + dirs * np.minimum(ranges, 1.0)[:, None]
        inside = small.workspace.contains(ends)
        for grid, belief in ((small, b_small), (large, b_large)):
            grid.integrate(origin, dirs[inside], ranges[inside], 1.0, belief)
    np.testing.assert_array_equal(small.logodds, large.logodds[:, :10, :5])
    np.testing.assert_array_equal(b_small, b_large[:, :10, :5])
    assert small.observed.sum() > 500


def test_detections_in_metres_are_marked_in_the_grid() -> None:
    apple = (2.05, 1.55, 1.05)  # 1 m in front of the camera, on the optical axis
    world = wall_world(targets=(apple,))
    cam = camera(world, size=64)
    belief = BeliefMap(world.workspace).labels
    reading = cam.observe(world.scenario.start, belief)
    assert reading.visible.tolist() == [0]
    assert cam.mesh.apple_radius == pytest.approx(VOXEL / 2)
    i, j, k = (np.array(apple) / VOXEL).astype(int)
    assert cam.grid.targets[i, j, k]


def test_drift_keeps_the_true_pose_in_the_box() -> None:
    rng = np.random.default_rng(0)
    drift = PoseDrift(LocalisationConfig(position_sigma_m=0.5), np.ones(3), rng, np.array(EXTENT))
    drift.offset = np.array([3.0, -5.0, 0.5])
    true = drift.true_pose(Pose(6.5, 1.0, 1.0, 0.0))
    assert (true.x, true.y, true.z) == pytest.approx((8.0, 0.0, 1.5))


def test_a_noisy_drifting_rendered_mission_flies_an_orchard_block() -> None:
    config = MissionConfig.from_yaml("configs/orchard-block.yaml").replace(budget=12.0)
    config = config.replace(
        sensor=config.sensor.replace(
            model="rendered", rendered=RenderedConfig(width=48, height=48)
        ),
        localisation=LocalisationConfig(position_sigma_m=0.05, yaw_sigma_rad=0.005),
    )
    world = World(make_scenario("orchard-block", 2000))
    runs = []
    for _ in range(2):
        mission = Mission(world, config, seed=3)
        planner = make_planner("greedy")
        planner.reset(mission, np.random.default_rng(3))
        while not planner.finished(mission):
            mission.step(planner.plan(mission))
        runs.append(mission)
    a, b = runs
    assert a.targets_found > 0
    assert a.drift is not None
    assert a.drift.flown_m > 5.0
    np.testing.assert_array_equal(np.asarray(a.path), np.asarray(b.path))
    assert a.targets_found == b.targets_found
    assert a.budget_used <= config.budget + 1e-9


def test_clearance_grows_with_the_reported_drift() -> None:
    cfg = LocalisationConfig(position_sigma_m=0.1, clearance_sigmas=2.0)
    drift = PoseDrift(cfg, np.ones(3), np.random.default_rng(0), np.array(EXTENT))
    assert drift.clearance_voxels(10.0) == 0
    drift.fly(np.array([25.0, 0.0, 0.0]))  # sigma 0.5 m: 1 m at two sigmas, 10 voxels
    assert drift.flown_m == pytest.approx(25.0)
    assert drift.clearance_voxels(1.0) == 1
    assert drift.clearance_voxels(4.0) == 4
    assert drift.clearance_voxels(10.0) == MAX_EXTRA_CLEARANCE_VOXELS  # capped


def test_a_drifting_mission_widens_its_graph_margin() -> None:
    base = MissionConfig(budget=3.0)
    sensor = base.sensor.replace(model="rendered", rendered=RenderedConfig(width=32, height=32))
    drift = LocalisationConfig(position_sigma_m=0.15, clearance_sigmas=2.0)
    world = World(make_scenario("random", 2000))
    mission = Mission(world, base.replace(sensor=sensor, localisation=drift), seed=1)
    planner = make_planner("greedy")
    planner.reset(mission, np.random.default_rng(1))
    margins = []
    while not planner.finished(mission):
        mission.step(planner.plan(mission))
        margins.append(mission.graph_builder.sampler.margin)
    assert margins[0] >= base.graph.margin_voxels
    assert margins[-1] > margins[0]  # 2 x 0.15 m x sqrt(about 150 m) is about 4 voxels of 1 m
    assert margins == sorted(margins)
    with pytest.raises(ConfigError, match="dynamic graph"):
        Mission(
            world,
            base.replace(
                sensor=sensor, localisation=drift, graph=base.graph.replace(kind="global")
            ),
        )
