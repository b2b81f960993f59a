"""Missions flown with the rendered camera, perception noise and pose drift."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("trimesh")
pytest.importorskip("embreex")

from ipp3d.cli.main import main
from ipp3d.errors import ConfigError
from ipp3d.evaluation.perception import map_agreement
from ipp3d.evaluation.runner import run_mission
from ipp3d.mission.config import MissionConfig
from ipp3d.mission.localisation import LocalisationConfig
from ipp3d.mission.mission import Mission
from ipp3d.online.simulated import RecordingSensor
from ipp3d.planners import make_planner
from ipp3d.sensing.camera import SensorConfig
from ipp3d.sensing.models import make_sensor
from ipp3d.sensing.rendered_config import PerceptionNoiseConfig
from ipp3d.world.generate import OrchardConfig, random_orchard
from ipp3d.world.pose import Pose
from ipp3d.world.scenario import Obstacle, Scenario
from ipp3d.world.voxels import FREE, OCCUPIED, UNKNOWN
from ipp3d.world.world import World

SMALL = OrchardConfig(n_trees=6, resolution=24, targets_range=(30, 40), expected_targets=35.0)
"""A small random orchard: quick to render and to fly."""


def run_cli(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    return int(exc.value.code or 0)


def config(noise: dict | None = None, drift: dict | None = None, budget: float = 1.5):
    sensor = SensorConfig(model="rendered", noise=PerceptionNoiseConfig(**(noise or {})))
    return MissionConfig(
        budget=budget,
        orchard=SMALL,
        sensor=sensor,
        localisation=LocalisationConfig(**(drift or {})),
    )


def fly(cfg: MissionConfig, seed: int = 4) -> Mission:
    world = World(random_orchard(seed, SMALL))
    return run_mission(world, make_planner("greedy", {}), cfg, seed=seed).mission


def test_cli_mission_flies_with_depth_images(tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = run_cli(["mission", "--scenario", "realistic-orchard", "--set", "sensor.model=rendered",
                    "--budget", "1", "--out", str(out), "--camera-frames"])  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sensor"] == "rendered"
    assert summary["images"] > 0
    assert summary["false_detections"] == 0
    assert summary["missed_detections"] == 0
    assert summary["targets_found"] <= summary["detections"]
    assert 0 < summary["map_occupied_iou"] <= 1
    frames = sorted((out / "camera").glob("step_*.png"))
    assert len(frames) == summary["steps"] + 1  # the initial scan and every step
    assert frames[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_html_page_shows_the_camera_pictures_without_camera_frames(tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = run_cli(["mission", "--set", "sensor.model=rendered", "--set", "orchard.n_trees=6",
                    "--set", "orchard.resolution=24", "--seed", "4", "--budget", "0.6",
                    "--out", str(out), "--html"])  # fmt: skip
    assert code == 0
    steps = json.loads((out / "summary.json").read_text())["steps"]
    html = (out / "mission.html").read_text(encoding="utf-8")
    figure = html[html.rindex("Plotly.newPlot(") :].encode("ascii").decode("unicode_escape")
    # a picture per record (the initial scan and every step), the last once more at the start
    assert figure.count('"source":"data:image/png;base64,') == steps + 2
    assert not (out / "camera").exists()  # picture files come with --camera-frames only


def test_recording_sensor_passes_on_the_rendered_frames() -> None:
    """A mission logged with --mcap flies a RecordingSensor: its page still gets pictures."""
    world = World(random_orchard(4, SMALL))
    sensor = RecordingSensor(make_sensor(SensorConfig(model="rendered"), world), world)
    assert sensor.last_frame is None
    sensor.observe(world.scenario.start, np.full(world.labels.shape, UNKNOWN, dtype=np.uint8))
    frame = sensor.last_frame
    assert frame is not None
    assert frame.range_m.shape == (128, 128)
    assert RecordingSensor(make_sensor(SensorConfig(), world), world).last_frame is None


def test_cli_refuses_noise_and_frames_without_the_rendered_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = run_cli(["mission", "--budget", "1", "--out", str(tmp_path / "a"),
                    "--set", "sensor.noise.miss_base=0.1"])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "needs model 'rendered'" in err[0]
    code = run_cli(["mission", "--budget", "1", "--out", str(tmp_path / "b"), "--camera-frames"])
    assert code == 2
    assert not (tmp_path / "b").exists()


def test_drift_needs_a_sensor_that_maps_from_a_believed_pose() -> None:
    cfg = MissionConfig(orchard=SMALL, localisation=LocalisationConfig(position_sigma_m=0.1))
    with pytest.raises(ConfigError, match="localisation"):
        Mission(World(random_orchard(0, SMALL)), cfg)


def test_noise_free_rendered_mission_maps_from_images() -> None:
    m = fly(config())
    belief, truth = m.belief.labels, m.world.labels
    assert m.path == m.true_path
    assert m.drift is None
    assert np.any(belief == FREE)
    assert np.any(belief == OCCUPIED)
    assert np.any(belief == UNKNOWN)
    # occupancy comes from the images: almost no voxel the belief calls free is solid
    assert map_agreement(belief, truth)["map_free_wrong"] < 0.01
    assert m.targets_found > 0
    assert m.false_detections == 0


def test_false_detections_feed_the_gp_but_never_the_score() -> None:
    clean = fly(config())
    noisy = fly(config(noise={"false_per_image": 3.0}))
    assert noisy.false_detections > 0
    assert noisy.sensor.false_detections == noisy.false_detections  # type: ignore[attr-defined]
    found = noisy.sensor.detections - noisy.false_detections  # type: ignore[attr-defined]
    assert noisy.targets_found <= found
    # the GP's utilities count every detection, the false ones too
    gp_count = float(np.sum(noisy.gp.train_y)) * noisy.expected_targets
    assert gp_count == pytest.approx(noisy.sensor.detections)  # type: ignore[attr-defined]
    assert gp_count > found
    assert clean.false_detections == 0


def test_drifting_mission_senses_from_the_true_path_and_is_reproducible() -> None:
    cfg = config(noise={"miss_base": 0.1, "position_sigma_m": 0.2},
                 drift={"position_sigma_m": 0.3, "yaw_sigma_rad": 0.02})  # fmt: skip
    a, b = fly(cfg), fly(cfg)
    assert [tuple(p) for p in a.true_path] == [tuple(p) for p in b.true_path]
    assert a.targets_found == b.targets_found
    assert np.array_equal(a.belief.labels, b.belief.labels)
    assert a.drift is not None
    assert a.drift.flown_m > 0
    gaps = [
        np.linalg.norm(np.subtract(p[:3], q[:3])) for p, q in zip(a.path, a.true_path, strict=True)
    ]
    assert gaps[0] == 0
    assert max(gaps) > 0
    assert any(
        abs(math.remainder(p.yaw - q.yaw, 2 * math.pi)) > 0
        for p, q in zip(a.path, a.true_path, strict=True)
    )
    summary = run_mission(a.world, make_planner("greedy", {}), cfg, seed=4).summary()
    assert summary["final_position_error_m"] > 0
    assert summary["flown_m"] > 0
    assert "detection_displacement_m" in summary
    assert "map_occupied_iou" in summary


def test_voxel_camera_summary_is_unchanged() -> None:
    world = World(random_orchard(4, SMALL))
    cfg = MissionConfig(budget=1.0, orchard=SMALL)
    summary = run_mission(world, make_planner("greedy", {}), cfg, seed=4).summary()
    assert "false_detections" not in summary
    assert "final_position_error_m" not in summary


def test_collisions_are_counted_on_the_true_path() -> None:
    wall = Obstacle((0.5, 0.0, 0.0), (0.6, 1.0, 1.0))
    scenario = Scenario(
        resolution=20,
        expected_targets=1.0,
        start=Pose(0.45, 0.1, 0.5, math.pi / 2),
        obstacles=(wall,),
    )
    leg = Pose(0.45, 0.6, 0.5, math.pi / 2)  # along the wall, in free space
    sensor = SensorConfig(model="rendered")
    believed = Mission(World(scenario), MissionConfig(sensor=sensor), seed=0)
    assert believed.fly_to(leg).collided is False
    tiny = LocalisationConfig(position_sigma_m=1e-9)  # on, but drifts by nanometres
    drifting = Mission(World(scenario), MissionConfig(sensor=sensor, localisation=tiny), seed=0)
    assert drifting.drift is not None
    drifting.drift.offset = np.array([0.1, 0.0, 0.0])  # the robot is really inside the wall
    result = drifting.fly_to(leg)
    assert result.collided is True
    assert drifting.collisions == 1
    assert drifting.path[-1] == leg  # it believes it flew the free leg
    assert drifting.true_path[-1].x == pytest.approx(0.55)
