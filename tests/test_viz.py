"""Mission pictures: the PNG still and the animated GIF are valid, complete images."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from PIL import Image

from ipp3d.evaluation.runner import MissionResult, run_mission
from ipp3d.mission import MissionConfig
from ipp3d.planners import make_planner
from ipp3d.viz.plot import (
    FRAME_DPI,
    FRAME_SIZE_IN,
    STILL_DPI,
    STILL_SIZE_IN,
    MissionAnimator,
    plot_mission,
)
from ipp3d.world import Obstacle, World, random_orchard


@pytest.fixture(scope="module")
def world() -> World:
    return World(random_orchard(1000))


@pytest.fixture(scope="module")
def recorded(world: World) -> tuple[MissionResult, MissionAnimator]:
    animator = MissionAnimator(world, title="greedy")
    result = run_mission(
        world, make_planner("greedy"), MissionConfig(budget=1.0), seed=0, on_step=animator.capture
    )
    return result, animator


def _pixels(size_in: tuple[float, float], dpi: int) -> tuple[int, int]:
    return round(size_in[0] * dpi), round(size_in[1] * dpi)


def _only(folder: Path, name: str) -> None:
    """``name`` is the folder's only entry: no temporary file was left behind."""
    assert sorted(p.name for p in folder.iterdir()) == [name]


def test_plot_mission_writes_a_png(recorded, tmp_path: Path) -> None:
    result, _ = recorded
    out = tmp_path / "mission.png"
    plot_mission(result, out, title="greedy")
    _only(tmp_path, "mission.png")
    with Image.open(out) as im:
        assert im.format == "PNG"
        assert im.size == _pixels(STILL_SIZE_IN, STILL_DPI)
        # not a blank canvas
        lo, hi = im.convert("L").getextrema()
        assert hi - lo > 100


def test_plot_mission_overwrites_atomically(recorded, tmp_path: Path) -> None:
    result, _ = recorded
    out = tmp_path / "mission.png"
    out.write_bytes(b"stale")
    plot_mission(result, out)
    _only(tmp_path, "mission.png")
    with Image.open(out) as im:
        im.verify()


def test_plot_mission_with_obstacles_and_metric_scale(tmp_path: Path) -> None:
    scenario = dataclasses.replace(
        random_orchard(3),
        obstacles=(Obstacle((0.3, 0.05, 0.0), (0.5, 0.1, 0.5)),),
        metric_scale=(40.0, 40.0, 10.0),
    )
    world = World(scenario)
    result = run_mission(world, make_planner("random"), MissionConfig(budget=0.3), seed=1)
    out = tmp_path / "sub" / "metric.png"
    plot_mission(result, out)
    with Image.open(out) as im:
        assert im.size == _pixels(STILL_SIZE_IN, STILL_DPI)


def test_animator_writes_an_animated_gif(recorded, tmp_path: Path) -> None:
    result, animator = recorded
    assert len(animator.states) == result.mission.steps + 1
    out = tmp_path / "mission.gif"
    animator.save_gif(out, fps=5)
    _only(tmp_path, "mission.gif")
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.size == _pixels(FRAME_SIZE_IN, FRAME_DPI)
        assert im.n_frames > 1
        assert im.info["loop"] == 0


def test_animator_frames_are_bounded_and_keep_the_last(world: World) -> None:
    animator = MissionAnimator(world, max_frames=5)
    result = run_mission(
        world, make_planner("greedy"), MissionConfig(budget=1.0), seed=0, on_step=animator.capture
    )
    n = result.mission.steps + 1
    assert n > 5
    picks = animator.frame_indices()
    assert len(picks) == 5
    assert picks[0] == 0
    assert picks[-1] == n - 1
    assert picks == sorted(set(picks))
    # captures are snapshots: later steps did not change earlier frames
    assert animator.states[0].path.shape[0] == 1
    assert animator.states[-1].path.shape[0] == n


def test_animator_rejects_bad_use(world: World, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="max_frames"):
        MissionAnimator(world, max_frames=0)
    animator = MissionAnimator(world)
    with pytest.raises(ValueError, match="nothing captured"):
        animator.save_gif(tmp_path / "empty.gif")
    other = MissionAnimator(World(random_orchard(1)))
    with pytest.raises(ValueError, match="different world"):
        run_mission(world, make_planner("greedy"), MissionConfig(budget=0.2), on_step=other.capture)
    assert not list(tmp_path.iterdir())
