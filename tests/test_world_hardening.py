"""Scenario hardening: buried targets, shared target voxels, undecodable and huge input."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ipp3d.belief import BeliefMap
from ipp3d.cli.main import main
from ipp3d.errors import ScenarioError
from ipp3d.mission import Mission, MissionConfig
from ipp3d.sensing import Camera, SensorConfig
from ipp3d.world import Pose, Scenario, World, grid_orchard, random_orchard, realistic_orchard
from ipp3d.world.scenario import buried_target
from ipp3d.world.voxels import TARGET, voxel_centre

RES = 50
EXAMPLE = {
    "resolution": RES,
    "expected_targets": 10,
    "start": [0.0, 0.0, 0.0, 1.5708],
    "trees": [{"center": [0.5, 0.5], "width": 0.06, "height": 0.8}],  # voxels 24..26
    "obstacles": [{"min": [0.2, 0.2, 0.0], "max": [0.25, 0.6, 0.5]}],  # x voxels 10..12
    "crowns": [{"center": [0.8, 0.8, 0.5], "radii": [0.05, 0.05, 0.1]}],
    "targets": [[0.47, 0.5, 0.4]],
}
SEEDS = range(30)


def _example(**changes) -> dict:
    data = copy.deepcopy(EXAMPLE)
    data.update(changes)
    return data


def _v(i: int) -> float:
    return (i + 0.5) / RES


# -- targets inside a solid --------------------------------------------------------------


@pytest.mark.parametrize(
    ("position", "solid"),
    [
        ([0.5, 0.5, 0.4], "trees[0]"),
        ([0.51, 0.49, 0.79], "trees[0]"),  # top voxel of the tree
        ([0.22, 0.4, 0.2], "obstacles[0]"),
        ([0.8, 0.8, 0.55], "crowns[0]"),
    ],
)
def test_target_inside_a_solid_is_refused(position, solid):
    data = _example(targets=[[0.1, 0.1, 0.1], [0.47, 0.5, 0.4], position])
    with pytest.raises(ScenarioError, match=rf"^scenario: targets\[2\] .* {solid[:-3]}\[0\]"):
        Scenario.from_dict(data)
    # a scenario built in code (no from_dict) is refused when rasterised
    bare = Scenario.from_dict(_example(targets=[]))
    scenario = Scenario(
        resolution=RES,
        expected_targets=10,
        start=bare.start,
        trees=bare.trees,
        obstacles=bare.obstacles,
        crowns=bare.crowns,
        targets=np.array(data["targets"]),
    )
    assert buried_target(scenario) == (2, solid)
    with pytest.raises(ScenarioError, match=rf"^targets\[2\] \[.*\] lies inside {solid[:-3]}"):
        World(scenario)


def test_buried_message_names_index_position_and_solid(tmp_path: Path):
    path = tmp_path / "buried.json"
    path.write_text(json.dumps(_example(targets=[[0.47, 0.5, 0.4], [0.5, 0.5, 0.4]])))
    with pytest.raises(ScenarioError) as info:
        Scenario.load(path)
    assert str(info.value) == (
        f"{path}: targets[1] [0.5, 0.5, 0.4] lies inside trees[0], where no camera can see it"
    )


def test_target_on_the_surface_of_a_solid_is_fine():
    data = _example(targets=[[0.47, 0.5, 0.4], [0.5, 0.5, 0.81], [0.27, 0.4, 0.2]])
    world = World(Scenario.from_dict(data))
    assert world.n_targets == 3


@pytest.mark.parametrize(
    "generate",
    [random_orchard, grid_orchard, realistic_orchard],
    ids=["random", "grid", "realistic"],
)
def test_generated_orchards_never_bury_a_target(generate):
    for seed in SEEDS:
        scenario = generate(seed)
        assert buried_target(scenario) is None, seed
        world = World(scenario)
        assert np.all(world.labels[tuple(world.target_voxels.T)] == TARGET)


# -- several targets in one voxel --------------------------------------------------------


def _shared_voxel_scene() -> Scenario:
    """Three apples in voxel (17, 25, 25), one in (17, 27, 25), camera at (10, 25, 25)."""
    c = np.array([_v(17), _v(25), _v(25)])
    offsets = np.array([[-0.006, 0.004, 0.0], [0.0, 0.0, 0.0], [0.005, -0.008, 0.009]])
    near = c + offsets  # all inside voxel (17, 25, 25)
    targets = [near[0], [_v(17), _v(27), _v(25)], near[1], near[2]]
    return Scenario(
        resolution=RES,
        expected_targets=10,
        start=Pose(_v(10), _v(25), _v(25), 0.0),
        targets=np.array(targets),
    )


def test_several_targets_in_one_voxel_all_count():
    world = World(_shared_voxel_scene())
    assert world.n_targets == 4
    assert world.targets_at((17, 25, 25)).tolist() == [0, 2, 3]
    assert world.targets_at(np.array([17, 27, 25])).tolist() == [1]
    assert world.targets_at((16, 25, 25)).tolist() == []
    assert len(world.slot_keys) == 2
    assert world.slot_start.tolist() == [0, 3, 4]
    assert np.count_nonzero(world.labels == TARGET) == 2


def test_seeing_a_shared_voxel_sees_all_its_targets_once():
    world = World(_shared_voxel_scene())
    camera = Camera(SensorConfig(), world)
    belief = BeliefMap(RES)
    for _ in range(2):
        obs = camera.observe(world.scenario.start, belief.labels)
        assert sorted(obs.visible.tolist()) == [0, 1, 2, 3]
    # looking away: nothing
    assert camera.observe(Pose(_v(10), _v(25), _v(25), np.pi), belief.labels).visible.size == 0


def test_mission_counts_shared_voxel_targets_once():
    world = World(_shared_voxel_scene())
    mission = Mission(world, MissionConfig(budget=1.0), seed=0)  # the initial scan sees them
    assert mission.targets_found == 4
    assert mission.discovered_pct == 100.0
    result = mission.fly_to(Pose(_v(12), _v(25), _v(25), 0.0))
    assert result.new_targets == 0
    assert mission.targets_found == 4


def test_scenario_file_with_a_shared_voxel_loads(tmp_path: Path):
    path = tmp_path / "shared.json"
    path.write_text(json.dumps(_example(targets=[[0.47, 0.5, 0.4], [0.471, 0.505, 0.41]])))
    world = World(Scenario.load(path))
    assert world.n_targets == 2
    assert world.targets_at(world.target_voxels[0]).tolist() == [0, 1]


VOXELS = st.tuples(st.integers(22, 28), st.integers(22, 28), st.integers(22, 28))
"""In front of a camera at voxel (18, 25, 25) looking along +x: in view and in range."""


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    voxels=st.lists(VOXELS, min_size=1, max_size=12, unique=True),
    copies=st.lists(st.integers(1, 3), min_size=12, max_size=12),
    seed=st.integers(0, 2**32 - 1),
    occlusion=st.booleans(),
)
def test_visible_targets_are_exactly_those_of_seen_target_voxels(voxels, copies, seed, occlusion):
    """One shot from scratch: a target is reported iff its voxel became TARGET in the
    belief, and at most once, so a shared voxel reports all of its targets."""
    rng = np.random.default_rng(seed)
    vox = np.repeat(np.array(voxels), copies[: len(voxels)], axis=0)
    vox = vox[rng.permutation(len(vox))]  # a voxel's targets need not have adjacent ids
    centres = voxel_centre(vox, RES) + rng.uniform(-0.45, 0.45, vox.shape) / RES
    start = Pose(_v(18), _v(25), _v(25), 0.0)
    world = World(Scenario(RES, 10, start, targets=centres))
    assert world.n_targets == len(vox)
    belief = BeliefMap(RES)
    obs = Camera(SensorConfig(occlusion=occlusion), world).observe(start, belief.labels)
    visible = obs.visible.tolist()
    assert len(visible) == len(set(visible))
    seen = belief.labels[tuple(world.target_voxels.T)] == TARGET
    assert sorted(visible) == np.flatnonzero(seen).tolist()
    assert seen.any()  # all lie in view and in range: the nearest is never hidden


# -- undecodable and huge input ----------------------------------------------------------

NOT_UTF8 = b'{"resolution": 50, "name": "caf\xe9"}'


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_non_utf8_scenario_file(tmp_path: Path, suffix: str):
    path = tmp_path / f"latin1{suffix}"
    path.write_bytes(NOT_UTF8)
    with pytest.raises(ScenarioError) as info:
        Scenario.load(path)
    assert str(info.value) == f"{path}: not UTF-8 text"


HUGE = "1" + "0" * 400


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (
            json.dumps(_example()).replace('"expected_targets": 10', f'"expected_targets": {HUGE}'),
            "expected_targets",
        ),
        (
            json.dumps(_example()).replace("[0.47, 0.5, 0.4]", f"[0.47, {HUGE}, 0.4]"),
            r"targets\[0\]",
        ),
        (
            json.dumps(_example()).replace('"height": 0.8', f'"height": -{HUGE}'),
            r"trees\[0\].height",
        ),
        (json.dumps(_example()).replace('"resolution": 50', f'"resolution": {HUGE}'), "resolution"),
    ],
)
def test_huge_integer_names_the_field(tmp_path: Path, text: str, field: str):
    path = tmp_path / "huge.json"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=rf"^{re.escape(str(path))}: {field}") as info:
        Scenario.load(path)
    message = str(info.value)
    assert "\n" not in message
    assert len(message) < 200  # the 401 digits are not echoed
    assert "401 digits" in message


def test_huge_integer_in_yaml(tmp_path: Path):
    path = tmp_path / "huge.yaml"
    path.write_text(f"resolution: 50\nexpected_targets: {HUGE}\nstart: [0, 0, 0, 0]\n")
    with pytest.raises(ScenarioError, match="expected_targets: expected a finite number"):
        Scenario.load(path)


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_integer_beyond_the_conversion_limit(tmp_path: Path, suffix: str):
    path = tmp_path / f"longer{suffix}"
    digits = "9" * 5000  # more digits than Python converts from text by default
    if suffix == ".json":
        path.write_text(f'{{"resolution": 50, "expected_targets": {digits}}}')
    else:
        path.write_text(f"resolution: 50\nexpected_targets: {digits}\n")
    expected = rf"^{re.escape(str(path))}: not valid {suffix[1:].upper()}"
    with pytest.raises(ScenarioError, match=expected):
        Scenario.load(path)


def test_huge_integer_built_in_code_is_refused():
    data = _example(expected_targets=10**5000)
    with pytest.raises(ScenarioError, match="expected_targets: expected a finite number"):
        Scenario.from_dict(data)
    data = _example(start=[0, 0, 0, 0, 10**5000])
    with pytest.raises(ScenarioError, match="start: expected a list of 4 numbers, got a list"):
        Scenario.from_dict(data)


def test_non_string_yaml_keys_are_reported(tmp_path: Path):
    path = tmp_path / "keys.yaml"
    path.write_text("resolution: 50\n1: 2\nfoo: 3\n")
    with pytest.raises(ScenarioError, match=r"unknown key 1 "):
        Scenario.load(path)
    data = _example(trees=[{"center": [0.5, 0.5], "width": 0.06, "height": 0.8, 7: 1, "x": 2}])
    with pytest.raises(ScenarioError, match=r"trees\[0\]: unknown key 7$"):
        Scenario.from_dict(data)


@pytest.mark.parametrize(
    ("name", "content", "needle"),
    [
        ("latin1.json", NOT_UTF8, "not UTF-8 text"),
        ("latin1.yaml", NOT_UTF8, "not UTF-8 text"),
        (
            "huge.json",
            json.dumps(_example())
            .replace('"expected_targets": 10', f'"expected_targets": {HUGE}')
            .encode(),
            "expected_targets: expected a finite number",
        ),
        (
            "buried.json",
            json.dumps(_example(targets=[[0.5, 0.5, 0.4]])).encode(),
            "targets[0] [0.5, 0.5, 0.4] lies inside trees[0]",
        ),
    ],
)
def test_cli_reports_bad_scenario_files_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, content: bytes, needle: str
):
    path = tmp_path / name
    path.write_bytes(content)
    argv = ["mission", "--scenario-file", str(path), "--budget", "1", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert err.startswith("ipp3d mission: error: ")
    assert needle in err
    assert "\n" not in err
    assert "Traceback" not in captured.err
