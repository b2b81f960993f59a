"""The interactive mission page: its figure, the file, the CLI flag, and a real browser.

The browser test opens ``mission.html`` in the system's headless Chromium (through the
DevTools protocol, ``scripts/screenshot_html.py``) and checks that the page draws a WebGL
scene without JavaScript errors and that moving the slider changes what is drawn (and, on
the page of a rendered-camera mission, the camera picture).
"""

from __future__ import annotations

import base64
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
from ipp3d.sensing.camera import SensorConfig
from ipp3d.sensing.rendered import Frame
from ipp3d.viz.camera import frame_thumbnail_png, thumbnail_size
from ipp3d.viz.html import (
    CAMERA_IMAGE_MAX_PX,
    DECIMALS,
    SCENE_DOMAIN_X,
    MissionRecord,
    mission_figure,
    write_mission_html,
)
from ipp3d.world import World, random_orchard
from ipp3d.world.generate import OrchardConfig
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
SMALL = OrchardConfig(n_trees=6, resolution=24, targets_range=(30, 40), expected_targets=35.0)
"""A small orchard for the rendered camera: quick to render and to fly."""
RENDERED_BUDGET = 1.0
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
DATA_URI = re.compile(r"data:image/png;base64,([A-Za-z0-9+/=]+)")
MAX_PICTURE_BYTES = 20_000
"""A camera picture of the page stays small (a 128 x 128 range image is a few kB)."""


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


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> tuple[MissionRecord, Path]:
    """A short mission with the rendered camera, recorded, and its page."""
    pytest.importorskip("trimesh")
    pytest.importorskip("embreex")
    world = World(random_orchard(4, SMALL))
    record = MissionRecord(world)
    cfg = MissionConfig(
        budget=RENDERED_BUDGET, orchard=SMALL, sensor=SensorConfig(model="rendered")
    )
    run_mission(world, make_planner("greedy"), cfg, seed=4, on_step=record.capture)
    path = tmp_path_factory.mktemp("rendered") / "mission.html"
    write_mission_html(path, record, title="greedy rendered")
    return record, path


def _figure_text(html: str) -> str:
    """The page's figure (the part after plotly.js), its JSON escapes (``\\u002f``) undone."""
    return html[html.rindex("Plotly.newPlot(") :].encode("ascii").decode("unicode_escape")


def _pictures(text: str) -> list[bytes]:
    return [base64.b64decode(m) for m in DATA_URI.findall(text)]


def _png_size(png: bytes) -> tuple[int, int]:
    assert png[:8] == PNG_SIGNATURE
    with Image.open(io.BytesIO(png)) as im:
        return im.size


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


def test_rendered_mission_page_shows_one_camera_picture_per_step(rendered) -> None:
    record, path = rendered
    n = len(record.steps)
    assert n > 5
    assert all(s.camera_png is not None for s in record.steps)
    fig = mission_figure(record)
    (image,) = (i for i, t in enumerate(fig["data"]) if t["type"] == "image")
    for frame in fig["frames"]:
        assert image in frame["traces"]
    sources = [f["data"][f["traces"].index(image)]["source"] for f in fig["frames"]]
    assert sources == [_data_uri(s.camera_png) for s in record.steps]
    assert fig["data"][image]["source"] == sources[-1]  # the page opens at the last step
    assert fig["layout"]["scene"]["domain"]["x"][1] < SCENE_DOMAIN_X[1]  # room beside it
    # the page: each step's picture once in its frame, the last one again in the data
    pictures = _pictures(_figure_text(path.read_text(encoding="utf-8")))
    assert len(pictures) == n + 1
    assert pictures[0] == record.steps[-1].camera_png
    assert pictures[1:] == [s.camera_png for s in record.steps]
    side = min(CAMERA_IMAGE_MAX_PX, 128)  # the camera's default image is 128 x 128
    assert {_png_size(p) for p in pictures} == {(side, side)}
    assert max(len(p) for p in pictures) < MAX_PICTURE_BYTES
    # the pictures differ: the camera sees different things along the path
    assert len({s.camera_png for s in record.steps}) > 1


def test_voxel_camera_page_has_no_camera_pictures(recorded, page_file: Path) -> None:
    _, record = recorded
    assert all(s.camera_png is None for s in record.steps)
    fig = mission_figure(record)
    assert all(t["type"] != "image" for t in fig["data"])
    assert "xaxis2" not in fig["layout"]
    assert "annotations" not in fig["layout"]
    assert fig["layout"]["scene"]["domain"]["x"] == list(SCENE_DOMAIN_X)
    assert not DATA_URI.search(_figure_text(page_file.read_text(encoding="utf-8")))


def test_camera_thumbnails_are_capped_keeping_the_aspect() -> None:
    height, width = 96, 200
    rng = np.linspace(1.0, 9.0, height * width, dtype=np.float32).reshape(height, width)
    rng[:10] = np.nan
    instance = np.full((height, width), -1, dtype=np.int64)
    instance[40:50, 60:80] = 3
    frame = Frame(rng, instance, np.array([[45.0, 70.0], [20.0, 150.0]]), np.array([False, True]))
    assert thumbnail_size(frame, CAMERA_IMAGE_MAX_PX) == (128, 61)
    assert thumbnail_size(frame, 400) == (width, height)  # never enlarged
    png = frame_thumbnail_png(frame, CAMERA_IMAGE_MAX_PX)
    assert _png_size(png) == (128, 61)
    with Image.open(io.BytesIO(png)) as im:
        rgb = np.asarray(im.convert("RGB"), dtype=np.int16)
    assert (rgb[:3] == 0).all()  # no return: black
    red = (rgb[..., 0] > 170) & (rgb[..., 1] < 120) & (rgb[..., 2] < 120)
    assert red[27:31, 40:50].mean() > 0.5  # the apple's pixels, tinted
    with pytest.raises(ValueError, match="max_side"):
        thumbnail_size(frame, 0)


def _data_uri(png: bytes | None) -> str:
    assert png is not None
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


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


def test_rendered_page_shows_each_steps_camera_picture_in_headless_chromium(rendered) -> None:
    helper = _browser_helper()
    if helper.find_chromium() is None:
        pytest.skip(f"Chromium not installed (for this test: {helper.INSTALL_HINT})")
    pytest.importorskip("websocket", reason="websocket-client missing: pip install -e '.[dev]'")
    record, path = rendered
    last = len(record.steps) - 1
    # a step whose picture differs from the last one's, so the change is visible
    step = next(
        i for i, s in enumerate(record.steps) if s.camera_png != record.steps[-1].camera_png
    )
    div = "mission"
    picture = f"#{div} .imagelayer image"
    href = f"document.querySelector('{picture}').getAttribute('href')"
    with helper.HeadlessPage() as page:
        helper.open_mission_page(page, path, div)
        assert page.evaluate(_frame_ready(div, last))
        assert page.evaluate(href) == _data_uri(record.steps[last].camera_png)
        box = page.rect(picture)
        assert min(box["width"], box["height"]) > MIN_CANVAS_PX
        helper.show_step(page, step, div)
        page.wait_until(_frame_ready(div, step))
        page.wait_until(f"{href} === '{_data_uri(record.steps[step].camera_png)}'")
        assert page.errors == []
