"""The interactive mission page: its figure, the file, the CLI flag, and a real browser.

The browser test opens ``mission.html`` in the system's headless Chromium (through the
DevTools protocol, ``scripts/screenshot_html.py``) and checks that the page draws a WebGL
scene without JavaScript errors and that moving the slider changes what is drawn.
"""

from __future__ import annotations

import importlib.util
import io
import json
import re
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from PIL import Image

from ipp3d.cli.main import main as cli_main
from ipp3d.evaluation.runner import MissionResult, run_mission
from ipp3d.mission import MissionConfig
from ipp3d.planners import make_planner
from ipp3d.viz.html import DECIMALS, MissionRecord, mission_figure, write_mission_html
from ipp3d.world import World, random_orchard
from ipp3d.world.realistic import realistic_orchard

ROOT = Path(__file__).resolve().parents[1]
BUDGET = 1.5
"""A short mission: a few dozen steps, enough for the slider to change the scene."""
PLOTLY_JS_MIN_BYTES = 3_000_000
"""The embedded plotly.js is several MB: the page needs no network."""
MIN_SCENE_COLOURS = 50
MIN_SCENE_STD = 10.0
"""A drawn scene has many colours and contrast; a blank canvas has neither."""
MIN_CHANGED_FRACTION = 0.002
"""Share of the scene's pixels that must change when the slider moves."""
MIN_CANVAS_PX = 100
PIXEL_TOLERANCE = 30
"""A pixel counts as changed when a channel differs by more than this (antialiasing)."""


@pytest.fixture(scope="module")
def world() -> World:
    return World(random_orchard(1000))


@pytest.fixture(scope="module")
def recorded(world: World) -> tuple[MissionResult, MissionRecord]:
    record = MissionRecord(world)
    result = run_mission(
        world, make_planner("greedy"), MissionConfig(budget=BUDGET), seed=0, on_step=record.capture
    )
    return result, record


@pytest.fixture(scope="module")
def page_file(recorded, tmp_path_factory: pytest.TempPathFactory) -> Path:
    _, record = recorded
    path = tmp_path_factory.mktemp("html") / "mission.html"
    write_mission_html(path, record, title="greedy on random-1000")
    return path


def _trace(fig: dict, name: str) -> int:
    return next(i for i, t in enumerate(fig["data"]) if t.get("name") == name)


def test_figure_has_one_frame_per_step_updating_only_the_step_traces(recorded) -> None:
    result, record = recorded
    mission = result.mission
    fig = mission_figure(record, "greedy")
    assert len(record.steps) == mission.steps + 1
    frames = fig["frames"]
    assert [f["name"] for f in frames] == [str(i) for i in range(mission.steps + 1)]
    per_step = frames[0]["traces"]
    assert all(f["traces"] == per_step for f in frames)
    assert len(per_step) < len(fig["data"])  # trees, start, end, curve are not repeated
    # the figure starts at the last step: the final discovered mask, pose and graph
    targets = fig["data"][_trace(fig, "targets")]
    assert targets["marker"]["color"] == mission.discovered.astype(int).tolist()
    assert len(targets["x"]) == mission.world.n_targets
    assert "x" not in frames[0]["data"][per_step.index(_trace(fig, "targets"))]
    path = fig["data"][_trace(fig, "path so far")]
    assert len(path["x"]) == len(mission.path)
    assert path["x"][-1] == round(mission.pose.x, DECIMALS)
    # each frame's path ends at that step's pose
    i_path = per_step.index(_trace(fig, "path so far"))
    for i, frame in enumerate(frames):
        assert len(frame["data"][i_path]["x"]) == i + 1
    # found targets only grow along the frames
    i_targets = per_step.index(_trace(fig, "targets"))
    found = np.array([f["data"][i_targets]["marker"]["color"] for f in frames])
    assert (np.diff(found, axis=0) >= 0).all()
    assert "% discovered" in frames[-1]["layout"]["title"]["text"]


def test_candidates_are_the_graph_positions_coloured_by_gp_mean(recorded) -> None:
    result, record = recorded
    mission = result.mission
    graph = mission.graph
    step = record.steps[-1]
    n_pos, n_yaw = graph.n_positions, graph.n_yaws
    assert step.positions.shape == (n_pos, 3)
    np.testing.assert_array_equal(step.positions, graph.poses[: n_pos * n_yaw : n_yaw, :3])
    best = mission.graph_mean[: n_pos * n_yaw].reshape(n_pos, n_yaw).max(axis=1)
    np.testing.assert_allclose(step.value, best)
    fig = mission_figure(record)
    legend = [t.get("name", "") for t in fig["data"]]
    assert any("GP mean" in name for name in legend)
    lo, hi = fig["layout"]["coloraxis"]["cmin"], fig["layout"]["coloraxis"]["cmax"]
    assert lo < hi  # one colour range for every step


def test_page_is_self_contained(page_file: Path) -> None:
    html = page_file.read_text(encoding="utf-8")
    assert page_file.stat().st_size > PLOTLY_JS_MIN_BYTES
    assert not re.search(r"<script[^>]+src=", html), "a script is loaded from elsewhere"
    figure_json = html[html.rindex("Plotly.newPlot(") :]
    assert not re.findall(r"https?:", figure_json)
    assert sorted(p.name for p in page_file.parent.iterdir()) == ["mission.html"]


def test_figure_numbers_are_rounded(recorded) -> None:
    _, record = recorded
    text = json.dumps(mission_figure(record))
    assert not re.findall(rf"\d\.\d{{{DECIMALS + 1},}}", text)[:5]


def test_crowns_obstacles_and_metric_axes(tmp_path: Path) -> None:
    world = World(realistic_orchard(0))
    record = MissionRecord(world)
    run_mission(
        world, make_planner("random"), MissionConfig(budget=0.2), seed=1, on_step=record.capture
    )
    fig = mission_figure(record)
    names = {t.get("name") for t in fig["data"] if t["type"] == "mesh3d"}
    assert names == {"crowns", "obstacles"}
    assert fig["layout"]["scene"]["xaxis"]["title"]["text"] == "x [m]"
    size = write_mission_html(tmp_path / "m.html", record)
    assert size == (tmp_path / "m.html").stat().st_size


def test_empty_record_and_foreign_mission_are_refused(world: World) -> None:
    record = MissionRecord(world)
    with pytest.raises(ValueError, match="nothing recorded"):
        mission_figure(record)
    other = World(random_orchard(1001))
    with pytest.raises(ValueError, match="different world"):
        run_mission(
            other, make_planner("random"), MissionConfig(budget=0.2), on_step=record.capture
        )


def test_mission_command_writes_mission_html(tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["mission", "--planner", "greedy", "--seed", "0", "--budget", "0.5"]
    assert cli_main([*args, "--out", str(out), "--html"]) == 0
    html = (out / "mission.html").read_text(encoding="utf-8")
    figure = html[html.rindex("Plotly.newPlot(") :].encode("ascii").decode("unicode_escape")
    assert "greedy on random-0" in figure
    summary = json.loads((out / "summary.json").read_text())
    assert f"step {summary['steps']}/{summary['steps']}" in figure
    plain = tmp_path / "plain"
    assert cli_main([*args, "--out", str(plain)]) == 0
    assert not (plain / "mission.html").exists()


# -- in a real browser ---------------------------------------------------------------------
def _browser_helper() -> ModuleType:
    """``scripts/screenshot_html.py`` as a module (it is a script, not part of the package)."""
    path = ROOT / "scripts" / "screenshot_html.py"
    spec = importlib.util.spec_from_file_location("screenshot_html", path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _scene_pixels(png: bytes) -> np.ndarray:
    with Image.open(io.BytesIO(png)) as im:
        return np.asarray(im.convert("RGB"), dtype=np.int16)


def _frame_ready(div: str, step: int) -> str:
    return (
        f"document.getElementById('{div}')._fullLayout.title.text.includes('step {step}/')"
        f" && document.getElementById('{div}')._fullLayout.sliders[0].active === {step}"
    )


def test_page_renders_and_animates_in_headless_chromium(recorded, page_file: Path) -> None:
    helper = _browser_helper()
    if helper.find_chromium() is None:
        pytest.skip(f"Chromium not installed (for this test: {helper.INSTALL_HINT})")
    pytest.importorskip("websocket", reason="websocket-client missing: pip install -e '.[dev]'")
    result, record = recorded
    last = result.mission.steps
    div = "mission"
    with helper.HeadlessPage() as page:
        helper.open_mission_page(page, page_file, div)
        assert page.evaluate(_frame_ready(div, last))
        canvas = page.rect(f"#{div} .gl-container canvas")
        assert min(canvas["width"], canvas["height"]) > MIN_CANVAS_PX
        assert page.evaluate(
            f"!document.getElementById('{div}').innerText.includes('WebGL is not supported')"
        )
        scene = canvas
        before = _scene_pixels(page.screenshot(scene))
        assert np.unique(before.reshape(-1, 3), axis=0).shape[0] > MIN_SCENE_COLOURS
        assert before.std() > MIN_SCENE_STD

        # a click at the slider's left end moves it to step 0, as a user would
        rail = page.rect(f"#{div} .slider-rail-rect")
        page.click(rail["x"] + 1.0, rail["y"] + rail["height"] / 2.0)
        page.wait_until(_frame_ready(div, 0))
        page.settle()
        after = _scene_pixels(page.screenshot(scene))
        changed = (np.abs(after - before).max(axis=2) > PIXEL_TOLERANCE).mean()
        assert changed > MIN_CHANGED_FRACTION, f"only {changed:.4%} of the scene changed"
        trace_len = f"document.getElementById('{div}').data.find(t => t.name === '%s').x.length"
        assert page.evaluate(trace_len % "path so far") == 1
        # a frame only updates the target colours: their positions stay
        assert page.evaluate(trace_len % "targets") == record.world.n_targets

        middle = last // 2
        helper.show_step(page, middle, div)
        page.wait_until(_frame_ready(div, middle))
        assert page.evaluate(trace_len % "path so far") == middle + 1
        assert page.errors == []
