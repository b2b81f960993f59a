"""Ray density follows the grid: no target slips between rays at fine resolutions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipp3d.belief import BeliefMap
from ipp3d.errors import ConfigError
from ipp3d.mission import MissionConfig
from ipp3d.sensing import Camera, SensorConfig
from ipp3d.sensing.camera import MAX_RAYS_PER_AXIS
from ipp3d.world import Pose, Scenario, World
from ipp3d.world.voxels import voxel_centre, voxel_index

RESOLUTIONS = [50, 100, 200]
RANGE = SensorConfig().max_range


def _world(resolution: int, targets: np.ndarray, eye: np.ndarray) -> World:
    return World(
        Scenario(
            resolution=resolution,
            expected_targets=10,
            start=Pose(*eye, 0.0),
            targets=np.asarray(targets, dtype=float).reshape(-1, 3),
        )
    )


def _eye(resolution: int) -> np.ndarray:
    """A camera at the centre of a voxel near x = 0.3, looking along +x."""
    return voxel_centre(np.array([0.3, 0.5, 0.5]) * resolution // 1, resolution)


def _seen(world: World, config: SensorConfig | None = None) -> list[int]:
    camera = Camera(config or SensorConfig(), world)
    obs = camera.observe(world.scenario.start, BeliefMap(world.resolution).labels)
    return sorted(obs.visible.tolist())


def test_derived_ray_count():
    config = SensorConfig()
    assert config.rays_per_axis is None
    assert config.rays_for(50) == 48  # the historical default: results at 50 unchanged
    assert config.rays_for(100) == 96
    assert config.rays_for(200) == 192
    assert config.rays_for(25) == 24
    assert config.rays_for(512) == 492
    assert SensorConfig(rays_per_axis=30).rays_for(200) == 30  # explicit wins
    assert SensorConfig(max_range=2.0).rays_for(512) == MAX_RAYS_PER_AXIS
    assert SensorConfig(max_range=0.001).rays_for(4) == 2
    # the wider axis decides; a 60 degree view needs fewer rays
    assert SensorConfig(fov_h_deg=60.0, fov_v_deg=60.0).rays_for(50) == math.ceil(
        4 * RANGE * math.tan(math.radians(30)) * 50
    )
    assert SensorConfig(fov_h_deg=60.0, fov_v_deg=120.0).rays_for(50) == SensorConfig(
        fov_h_deg=120.0
    ).rays_for(50)


@pytest.mark.parametrize("resolution", RESOLUTIONS)
def test_ray_cell_at_full_range_is_at_most_half_a_voxel(resolution):
    n = SensorConfig().rays_for(resolution)
    width = 2 * RANGE * math.tan(math.radians(45))
    assert width / n <= 0.5 / resolution + 1e-12
    assert width / (n - 1) > 0.5 / resolution  # and no ray more than needed


def test_camera_uses_the_derived_count():
    eye = _eye(100)
    camera = Camera(SensorConfig(), _world(100, [], eye))
    assert camera.rays_per_axis == 96
    assert camera.ray_directions(0.0).shape == (96 * 96, 3)
    camera = Camera(SensorConfig(rays_per_axis=48), _world(100, [], eye))
    assert camera.ray_directions(0.0).shape == (48 * 48, 3)


def test_config_accepts_null_and_explicit_counts():
    assert MissionConfig().sensor.rays_per_axis is None
    config = MissionConfig().with_overrides(["sensor.rays_per_axis=96"])
    assert config.sensor.rays_per_axis == 96
    config = config.with_overrides(["sensor.rays_per_axis=null"])
    assert config.sensor.rays_per_axis is None
    for bad in (1, MAX_RAYS_PER_AXIS + 1):
        with pytest.raises(ConfigError, match="rays_per_axis"):
            SensorConfig(rays_per_axis=bad)


def _far(eye: np.ndarray, u: float, v: float, distance: float, resolution: int) -> np.ndarray:
    """Centre of the voxel ``distance`` from ``eye`` along image coordinates ``(u, v)``."""
    direction = np.array([1.0, u, v]) / math.sqrt(1 + u * u + v * v)
    return voxel_centre(voxel_index(eye + distance * direction, resolution), resolution)


@pytest.mark.parametrize("resolution", RESOLUTIONS)
@pytest.mark.parametrize(
    ("u", "v"),
    [(0.0, 0.0), (0.93, 0.93), (-0.93, 0.93), (0.93, -0.93), (0.0, 0.9), (0.9, 0.0)],
    ids=["axis", "corner", "corner-left", "corner-down", "top-edge", "side-edge"],
)
def test_lone_target_near_max_range_is_seen(resolution, u, v):
    """On the axis (widest angle between rays) and in the far corners of the view."""
    eye = _eye(resolution)
    distance = RANGE - 2.0 / resolution
    target = _far(eye, u, v, distance, resolution)
    assert np.linalg.norm(target - eye) < RANGE
    world = _world(resolution, [target], eye)
    assert _seen(world) == [0]
    assert _seen(world, SensorConfig(occlusion=False)) == [0]


@pytest.mark.parametrize("resolution", RESOLUTIONS)
def test_every_voxel_of_a_far_wall_is_seen(resolution):
    """A wall of targets across the view near the end of the range: none slips between rays."""
    eye = _eye(resolution)
    depth = 0.16
    half = depth * 0.95  # stays inside the 90 degree view
    x = voxel_index(eye + np.array([depth, 0.0, 0.0]), resolution)[0]
    lo = voxel_index(eye - half, resolution)
    hi = voxel_index(eye + half, resolution)
    ys, zs = np.meshgrid(np.arange(lo[1], hi[1] + 1), np.arange(lo[2], hi[2] + 1), indexing="ij")
    wall = np.stack([np.full(ys.size, x), ys.ravel(), zs.ravel()], axis=1)
    centres = voxel_centre(wall, resolution)
    wall = wall[np.linalg.norm(centres - eye, axis=1) < RANGE - 1.0 / resolution]
    world = _world(resolution, voxel_centre(wall, resolution), eye)
    assert world.n_targets > 100
    assert _seen(world) == list(range(world.n_targets))
