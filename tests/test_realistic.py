"""The realistic orchard (paper Sec. IV-E), ellipsoidal crowns and metric path outputs."""

from __future__ import annotations

import copy
import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from ipp3d.cli.main import main
from ipp3d.errors import ScenarioError
from ipp3d.evaluation.metrics import UAV_SPEED_M_S, flight_time_s, metric_path_length
from ipp3d.evaluation.runner import run_mission
from ipp3d.mission import MissionConfig
from ipp3d.planners import make_planner
from ipp3d.world import Pose, RealisticOrchardConfig, Scenario, World, realistic_orchard
from ipp3d.world.solids import FACE_OFFSETS, crown_region
from ipp3d.world.voxels import FREE, OCCUPIED, TARGET, voxel_centre

CROWN_SCENE = {
    "resolution": 20,
    "expected_targets": 10,
    "start": [0.0, 0.0, 0.0, 0.0],
    "crowns": [{"center": [0.5, 0.5, 0.5], "radii": [0.2, 0.2, 0.3]}],
    "obstacles": [{"min": [0.48, 0.48, 0.0], "max": [0.52, 0.52, 0.3]}],
    "targets": [[0.525, 0.725, 0.525]],
}


@pytest.fixture(scope="module")
def orchard() -> Scenario:
    return realistic_orchard(0)


@pytest.fixture(scope="module")
def orchard_world(orchard: Scenario) -> World:
    return World(orchard)


# -- the generator -------------------------------------------------------------------------


def test_generator_is_deterministic(orchard: Scenario) -> None:
    assert realistic_orchard(0).to_dict() == orchard.to_dict()
    assert realistic_orchard(1).to_dict() != orchard.to_dict()


def test_layout_matches_the_paper(orchard: Scenario) -> None:
    cfg = RealisticOrchardConfig()
    assert orchard.metric_scale == (95.0, 95.0, 18.0)
    assert len(orchard.crowns) == 9
    assert len(orchard.obstacles) == 9  # one trunk per tree
    assert orchard.trees == ()
    assert orchard.targets.shape == (225, 3)
    assert orchard.expected_targets == 225.0
    assert orchard.resolution == cfg.resolution
    centres = np.array([c.center[:2] for c in orchard.crowns])
    jitter = cfg.position_jitter_m / 95.0
    for axis in range(2):
        rows = np.sort(centres[:, axis])
        np.testing.assert_allclose(rows, np.repeat(cfg.grid_centres, 3), atol=jitter + 1e-9)
    for crown, trunk in zip(orchard.crowns, orchard.obstacles, strict=True):
        # a rounded crown, wider than its trunk, on top of it
        assert crown.radii[0] == pytest.approx(crown.radii[1])
        assert trunk.max[0] - trunk.min[0] < crown.radii[0]
        assert trunk.min[2] == 0.0
        assert crown.center[2] - crown.radii[2] > 0.0
        assert crown.center[2] + crown.radii[2] <= 1.0


def test_crowns_are_round_not_boxes(orchard: Scenario) -> None:
    res = orchard.resolution
    _, inside = crown_region(orchard.crowns[0], res)
    box_volume = inside.size
    # an ellipsoid fills pi/6 of its bounding box
    assert inside.sum() / box_volume == pytest.approx(math.pi / 6, rel=0.15)
    # the bounding-box corners are free, the centre is crown
    mid = tuple(n // 2 for n in inside.shape)
    assert inside[mid]
    assert not inside[0, 0, 0]
    assert not inside[-1, -1, -1]


def test_apples_on_crown_surfaces_and_visible(orchard: Scenario, orchard_world: World) -> None:
    res = orchard.resolution
    bare = World(dataclasses.replace(orchard, targets=np.zeros((0, 3))))
    crown_mask = np.zeros_like(bare.labels, dtype=bool)
    for crown in orchard.crowns:
        region, inside = crown_region(crown, res)
        crown_mask[region] |= inside
    voxels = orchard_world.target_voxels
    assert len({tuple(v) for v in voxels}) == 225  # one apple per voxel
    band = RealisticOrchardConfig().fruit_band
    for v in voxels:
        assert bare.labels[tuple(v)] == FREE  # not inside a crown or trunk
        neighbours = [v + f for f in FACE_OFFSETS]
        inside = [n for n in neighbours if np.all((n >= 0) & (n < res))]
        assert any(crown_mask[tuple(n)] for n in inside), "apple not on a crown surface"
        assert any(orchard_world.labels[tuple(n)] == FREE for n in inside), "apple hidden"
    # each apple lies in its crown's fruit band
    z = voxel_centre(voxels, res)[:, 2]
    bottoms = np.array([c.center[2] - c.radii[2] for c in orchard.crowns])
    heights = np.array([2 * c.radii[2] for c in orchard.crowns])
    centres = np.array([c.center[:2] for c in orchard.crowns])
    owner = np.argmin(np.linalg.norm(orchard.targets[:, None, :2] - centres, axis=-1), axis=1)
    frac = (z - bottoms[owner]) / heights[owner]
    half_voxel = 0.5 / res / heights.min()
    assert np.all(frac >= band[0] - half_voxel)
    assert np.all(frac <= band[1] + half_voxel)
    # every tree carries apples
    assert len(set(owner.tolist())) == 9


def test_config_is_validated() -> None:
    with pytest.raises(Exception, match="fruit_band"):
        RealisticOrchardConfig(fruit_band=(0.8, 0.2))
    with pytest.raises(Exception, match="tallest"):
        RealisticOrchardConfig(crown_height_m=30.0)


# -- crowns in the scenario format --------------------------------------------------------


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_crowns_round_trip(tmp_path: Path, orchard: Scenario, suffix: str) -> None:
    path = tmp_path / f"orchard{suffix}"
    orchard.save(path)
    loaded = Scenario.load(path)
    assert loaded.to_dict() == orchard.to_dict()
    assert loaded.crowns == orchard.crowns
    np.testing.assert_array_equal(World(loaded).labels, World(orchard).labels)


def test_crown_rasterisation_by_hand() -> None:
    world = World(Scenario.from_dict(copy.deepcopy(CROWN_SCENE)))
    idx = np.argwhere(world.labels == OCCUPIED)
    centres = voxel_centre(idx, 20)
    inside = (((centres - 0.5) / np.array([0.2, 0.2, 0.3])) ** 2).sum(axis=1) <= 1.0
    trunk = (idx[:, 0] == 10) & (idx[:, 1] == 10) & (idx[:, 2] < 6)  # z from 0 to 0.3
    assert np.all(inside | trunk)  # every occupied voxel is crown or trunk
    # the crown's extreme voxels along x and z, and just beyond them
    assert world.labels[13, 10, 10] == OCCUPIED  # centre 0.675 < 0.7
    assert world.labels[14, 10, 10] == FREE  # centre 0.725 > 0.7
    assert world.labels[10, 10, 15] == OCCUPIED  # centre 0.775 < 0.8
    assert world.labels[10, 10, 16] == FREE
    assert world.labels[10, 14, 10] == TARGET


def test_tiny_crown_covers_its_voxel() -> None:
    data = copy.deepcopy(CROWN_SCENE)
    data["crowns"] = [{"center": [0.51, 0.51, 0.51], "radii": [0.001, 0.001, 0.001]}]
    data["obstacles"], data["targets"] = [], []
    world = World(Scenario.from_dict(data))
    assert np.argwhere(world.labels == OCCUPIED).tolist() == [[10, 10, 10]]


@pytest.mark.parametrize(
    ("crowns", "match"),
    [
        ({"center": [0.5, 0.5, 0.5]}, r"crowns\[0\]: missing key 'radii'"),
        ({"center": [0.5, 0.5], "radii": [0.1, 0.1, 0.1]}, r"crowns\[0\]\.center"),
        ({"center": [0.5, 0.5, 0.5], "radii": [0.1, 0.0, 0.1]}, r"crowns\[0\]: radii"),
        ({"center": [0.5, 1.5, 0.5], "radii": [0.1, 0.1, 0.1]}, r"crowns\[0\] centre"),
        ({"center": [0.5, 0.5, 0.5], "radii": [0.1, 0.1, 0.1], "r": 1}, "unknown key 'r'"),
    ],
)
def test_bad_crowns_are_rejected(crowns: dict, match: str) -> None:
    data = copy.deepcopy(CROWN_SCENE)
    data["crowns"] = [crowns]
    with pytest.raises(ScenarioError, match=match):
        Scenario.from_dict(data)


def test_scenarios_without_crowns_keep_their_format() -> None:
    data = copy.deepcopy(CROWN_SCENE)
    del data["crowns"]
    assert "crowns" not in Scenario.from_dict(data).to_dict()


# -- missions and metric outputs -----------------------------------------------------------


@pytest.mark.parametrize(("planner", "budget"), [("greedy", 0.8), ("oracle", 1.5)])
def test_short_mission_is_collision_free(orchard_world: World, planner: str, budget: float) -> None:
    result = run_mission(
        orchard_world, make_planner(planner), MissionConfig(), seed=1, budget=budget
    )
    assert result.mission.collisions == 0
    assert result.mission.steps > 0
    assert result.mission.budget_used <= budget + 1e-12


def test_metric_path_length_by_hand() -> None:
    path = [Pose(0.0, 0.0, 0.0, 0.0), Pose(1.0, 0.0, 0.0, 1.0), Pose(1.0, 0.0, 0.5, 2.0)]
    length = metric_path_length(path, (95.0, 95.0, 18.0))
    assert length == pytest.approx(95.0 + 9.0)
    diagonal = metric_path_length(np.array([[0.0, 0.0, 0.0], [0.1, 0.1, 0.1]]), (95, 95, 18))
    assert diagonal == pytest.approx(math.sqrt(9.5**2 + 9.5**2 + 1.8**2))
    assert metric_path_length(path[:1], (1.0, 1.0, 1.0)) == 0.0
    assert flight_time_s(length) == pytest.approx(104.0 / UAV_SPEED_M_S)
    with pytest.raises(ValueError, match="speed"):
        flight_time_s(1.0, 0.0)


def test_cli_reports_metric_length_and_flight_time(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["mission", "--scenario", "realistic-orchard", "--budget", "0.6", "--out", str(out)]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metric_scale_m_per_unit"] == [95.0, 95.0, 18.0]
    assert summary["uav_speed_m_s"] == UAV_SPEED_M_S
    time_s = summary["path_length_m"] / UAV_SPEED_M_S
    assert summary["flight_time_s"] == pytest.approx(time_s, abs=1e-3)
    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    points = np.array([[float(r[k]) for k in "xyz"] for r in rows])
    expected = metric_path_length(points, (95.0, 95.0, 18.0))
    assert summary["path_length_m"] == pytest.approx(expected, abs=1e-3)
    assert 0.0 < summary["path_length_m"] <= 95.0 * summary["budget_used"] + 1e-6
