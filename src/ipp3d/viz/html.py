"""An interactive mission page: one self-contained HTML file to explore a mission in a browser.

The page (plotly, its JavaScript embedded, so it opens without network access) shows the
3D scene, which the reader rotates, zooms and pans, and a slider with a play button that
steps through the mission: the pose and camera frustum at step ``t``, the targets found
up to ``t``, the candidate graph of step ``t`` coloured by the GP's mean utility, and a
2D curve of % discovered against budget spent with a marker at ``t``. A mission flown with
the rendered camera (``sensor.model=rendered``) also shows, beside the 3D view, the
camera's last picture at step ``t`` (range grey, apple pixels red, detection markers: the
picture of :mod:`ipp3d.viz.camera`), each at most :data:`CAMERA_IMAGE_MAX_PX` pixels a
side and embedded as a PNG data URI.

Record a mission with :class:`MissionRecord` (pass :meth:`MissionRecord.capture` as
``on_step`` to :func:`ipp3d.evaluation.runner.run_mission`), then call
:func:`write_mission_html`. To keep the file small, each animation frame updates only the
traces that change, floats are rounded to :data:`DECIMALS` places, candidates are drawn
once per position (not per yaw) and the trees are compact meshes.
"""

from __future__ import annotations

import base64
import functools
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import plotly.io as pio

from ipp3d.io import atomic_write_bytes
from ipp3d.viz.plot import (
    END_COLOUR,
    FOUND_COLOUR,
    MIN_BOX_RATIO,
    MISSED_COLOUR,
    OBSTACLE_STYLE,
    PATH_COLOUR,
    START_COLOUR,
    TREE_STYLE,
    VIEW_AZIMUTH,
    VIEW_ELEVATION,
    YAW_COLOUR,
)

if TYPE_CHECKING:
    from ipp3d.mission.mission import Mission
    from ipp3d.sensing.camera import SensorConfig
    from ipp3d.world.solids import Crown
    from ipp3d.world.world import World

DECIMALS = 4
"""Coordinates and values in the page are rounded to this many decimals."""
GRAPH_VALUE_LABEL = "GP mean utility"
"""What colours a candidate position: the GP's predicted mean of its best yaw."""
GRAPH_COLOURSCALE = ((0.0, "#f2c8fa"), (0.5, "#b15fd3"), (1.0, "#3b0a58"))
"""Light to dark purple (the still's graph colour), apart from the green of found targets."""

PAGE_HEIGHT_PX = 800
DIV_ID = "mission"
"""The id of the page's plot element (scripts reach the figure through it)."""
SCENE_DOMAIN_X = (0.0, 0.72)
CAMERA_SCENE_DOMAIN_X = (0.0, 0.5)
"""The scene's share of the width on a page that also shows the camera's pictures."""
CAMERA_DOMAIN_X = (0.52, 0.7)
CAMERA_DOMAIN_Y = (0.42, 0.92)
"""Where the camera picture of step t goes: between the scene and the curve."""
CAMERA_IMAGE_MAX_PX = 128
"""Largest side in pixels of a step's camera picture (a larger camera image is scaled
down): a picture is a few kB of PNG, so 100 steps add well under a MB to the page."""
CAMERA_LABEL = "camera at step t"
CAMERA_KEY = (
    "range: near is bright, black: no return<br>"
    "red: apple pixels  ·  yellow circle: detection<br>cyan cross: false detection"
)
"""The picture's key, under it."""
CURVE_DOMAIN_X = (0.76, 0.99)
CURVE_DOMAIN_Y = (0.58, 0.94)
COLOURBAR_Y = 0.4
LEGEND_Y = 0.3
CAMERA_DISTANCE = 2.0
"""Distance of the initial viewpoint from the scene's centre (plotly's box units)."""
CAMERA_CENTRE_Z = -0.1
"""The view aims a little below the box's centre: the box's low front corner stays in view."""

MESH_OPACITY_TREES = 0.28
MESH_OPACITY_OBSTACLES = 0.5
MESH_OPACITY_CROWNS = 0.35
EDGE_WIDTH = 2
CROWN_AZIMUTH = 14
"""Vertices around a crown's mesh rings (coarse: enough to read the shape, small)."""
CROWN_RINGS = 7
"""Latitude rings of a crown's mesh, the poles excluded."""

TARGET_SIZE = 3.5
TARGET_COLOURSCALE = (
    (0.0, MISSED_COLOUR),
    (0.5, MISSED_COLOUR),
    (0.5, FOUND_COLOUR),
    (1.0, FOUND_COLOUR),
)
"""Target colour 0 (not found yet) is grey, 1 (found) green."""
PATH_WIDTH = 5
FULL_PATH_WIDTH = 2
FULL_PATH_COLOUR = "rgba(31, 95, 191, 0.3)"
WAYPOINT_SIZE = 2
POSE_SIZE = 7
ENDPOINT_SIZE = 7
GRAPH_SIZE = 5
GRAPH_KEY_COLOUR = "#b15fd3"
CANDIDATES_LABEL = f"candidates of step t (colour: {GRAPH_VALUE_LABEL})"
UNREACHABLE_LABEL = "candidates out of budget"
UNREACHABLE_COLOUR = "#b0b0b0"
UNREACHABLE_SIZE = 2.5
FRUSTUM_WIDTH = 3
CURVE_COLOUR = PATH_COLOUR
CURVE_MARKER_SIZE = 10
CURVE_HEADROOM = 1.1
"""The curve's y axis reaches this factor above the highest % discovered."""
MIN_CURVE_TOP = 5.0
OFF_AXES = -1.0
"""A coordinate outside the curve's axes (which start at 0): such a point is not drawn."""

SLIDER_X = 0.22
"""The slider starts right of the play buttons and ends under the scene's right edge."""
FRAME_MS = 250
"""Duration of one animation frame when playing."""

_FRUSTUM_TRAIL = (1, 2, 3, 4, 1, 0, 2, None, 3, 0, 4)
"""The 8 edges of a camera pyramid as one polyline (0 = apex, 1-4 = far corners, None
= a break)."""
_BOX_TRIANGLES = (
    (0, 1, 3),
    (0, 3, 2),
    (4, 6, 7),
    (4, 7, 5),
    (0, 4, 5),
    (0, 5, 1),
    (2, 3, 7),
    (2, 7, 6),
    (0, 2, 6),
    (0, 6, 4),
    (1, 5, 7),
    (1, 7, 3),
)
"""The 12 triangles of a box's faces, as indices into :func:`_box_corners`."""
_CORNER_BITS = (np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1
_BOX_EDGES: tuple[tuple[int, int], ...] = (
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
)
_BOX_EDGES += ((0, 4), (1, 5), (2, 6), (3, 7))
_PLAY_ARGS = {"frame": {"duration": FRAME_MS, "redraw": True}, "transition": {"duration": 0}}


@dataclass(frozen=True)
class StepRecord:
    """What the page shows of one mission step (a snapshot, independent of the mission).

    Attributes:
        pose: ``(x, y, z, yaw)`` after the step (step 0: after the initial scan).
        discovered: bool mask over the world's targets.
        positions: ``m x 3`` distinct positions of the step's candidate graph.
        value: ``m`` GP mean of each position's best yaw.
        reachable: ``m`` bool: some yaw of the position is a legal action.
        budget_used: cost spent so far.
        steps: actions executed so far.
        camera_png: the rendered camera's last picture (:data:`CAMERA_IMAGE_MAX_PX` at
            most a side) as PNG bytes; None for a sensor that renders no images.
    """

    pose: np.ndarray
    discovered: np.ndarray
    positions: np.ndarray
    value: np.ndarray
    reachable: np.ndarray
    budget_used: float
    steps: int
    camera_png: bytes | None = None

    @classmethod
    def of(cls, mission: Mission) -> StepRecord:
        """Snapshot ``mission`` now (copies, so later steps don't leak in)."""
        graph = mission.graph
        n_valid, n_yaws = graph.n_valid, graph.n_yaws
        # valid nodes come first, position i owning nodes i*|D| ... (i+1)*|D| - 1
        mean = np.asarray(mission.graph_mean[:n_valid], dtype=np.float64)
        p = mission.pose
        return cls(
            pose=np.array((p.x, p.y, p.z, p.yaw), dtype=np.float64),
            discovered=mission.discovered.copy(),
            positions=graph.poses[:n_valid:n_yaws, :3].copy(),
            value=mean.reshape(-1, n_yaws).max(axis=1),
            reachable=np.asarray(graph.legal[:n_valid].reshape(-1, n_yaws).any(axis=1)),
            budget_used=float(mission.budget_used),
            steps=int(mission.steps),
            camera_png=_camera_png(mission),
        )

    @property
    def discovered_pct(self) -> float:
        """Percentage of the targets discovered (0 for a world without targets)."""
        n = self.discovered.shape[0]
        return 100.0 * int(np.count_nonzero(self.discovered)) / n if n else 0.0


class MissionRecord:
    """A mission recorded step by step for :func:`write_mission_html`.

    Pass :meth:`capture` as ``on_step`` to :func:`ipp3d.evaluation.runner.run_mission`.
    """

    def __init__(self, world: World) -> None:
        self.world = world
        self.steps: list[StepRecord] = []
        self.budget = 0.0
        self.sensor: SensorConfig | None = None

    def capture(self, mission: Mission) -> None:
        """Record the mission's current state (call after the initial scan and every step)."""
        if mission.world is not self.world:
            raise ValueError("capture: the mission flies in a different world than the record")
        self.budget = float(mission.budget)
        self.sensor = mission.config.sensor
        self.steps.append(StepRecord.of(mission))


_SLIDER_RELEASE_JS = """
(function () {
  // plotly.js marks its slider as dragged on a press and unmarks it on the release. When
  // the frame the press asked for relayouts the figure in between (every frame sets the
  // title), the mark is copied into the new layout and the release clears only the old
  // copy: the slider then ignores every later frame (Play no longer moves it). A release
  // always ends a drag, so clear the mark on every slider after plotly has seen it.
  var gd = document.getElementById('{plot_id}');
  function release() {
    setTimeout(function () {
      ((gd._fullLayout || {}).sliders || []).forEach(function (s) { s._dragging = false; });
    }, 0);
  }
  document.addEventListener('mouseup', release, true);
  document.addEventListener('touchend', release, true);
})();
"""
"""Page script run after the figure is drawn: works around a stuck-slider race in plotly.js."""


def _camera_png(mission: Mission) -> bytes | None:
    """The mission sensor's last frame as a small PNG (None: it renders no images)."""
    frame = getattr(mission.sensor, "last_frame", None)
    if frame is None:
        return None
    from ipp3d.viz.camera import frame_thumbnail_png

    return frame_thumbnail_png(frame, CAMERA_IMAGE_MAX_PX)


def write_mission_html(path: Path | str, record: MissionRecord, title: str | None = None) -> int:
    """Write the recorded mission as one self-contained interactive HTML page.

    ``title`` (typically "planner on world") heads the page. Returns the file's size in
    bytes (about 4.8 MB of it is plotly's embedded JavaScript; the camera's pictures, when
    recorded, a few kB a step).
    """
    html = pio.to_html(
        mission_figure(record, title),
        include_plotlyjs=True,
        include_mathjax=False,
        full_html=True,
        auto_play=False,
        default_width="100%",
        default_height=f"{PAGE_HEIGHT_PX}px",
        div_id=DIV_ID,
        config={"displaylogo": False, "responsive": True, "scrollZoom": True},
        validate=True,
        post_script=_SLIDER_RELEASE_JS,
    )
    data = html.encode("utf-8")
    atomic_write_bytes(Path(path), data)
    return len(data)


def mission_figure(record: MissionRecord, title: str | None = None) -> dict[str, Any]:
    """The page's plotly figure as a plain dict: static traces, one frame per step.

    The figure starts at the last step (the whole mission, as in ``mission.png``). A
    frame carries only the changing values of the per-step traces; plotly merges them
    into the traces' styles. When a step recorded a camera picture, an image trace (its
    own axes, between the scene and the curve) shows each step's picture.
    """
    if not record.steps or record.sensor is None:
        raise ValueError("mission_figure: nothing recorded yet")
    world, steps = record.world, record.steps
    heading = title or world.scenario.name or "mission"
    static = [*_world_traces(world), *_path_traces(steps), *_curve_traces(steps)]
    camera = _camera_size(steps)
    styles = _step_styles(world) + ([] if camera is None else [_camera_style()])
    first = len(static)
    frames: list[dict[str, Any]] = [
        {
            "name": str(i),
            "data": _step_data(record, i) + ([] if camera is None else [_camera_data(steps[i])]),
            "traces": list(range(first, first + len(styles))),
            "layout": {"title": {"text": _title(heading, record, i)}},
        }
        for i in range(len(steps))
    ]
    last = len(steps) - 1
    dynamic = [_merged(style, d) for style, d in zip(styles, frames[last]["data"], strict=True)]
    layout = _layout(record, heading, last, camera)
    return {"data": static + dynamic, "layout": layout, "frames": frames}


# -- static traces -------------------------------------------------------------------------
def _world_traces(world: World) -> list[dict[str, Any]]:
    """Trees, crowns and obstacles as compact meshes (plus box edges), and the targets' key."""
    scenario = world.scenario
    top = scenario.workspace.upper
    traces: list[dict[str, Any]] = []
    if scenario.trees:
        boxes = [t.box for t in scenario.trees]
        traces.append(_box_mesh(boxes, "trees", TREE_STYLE.face, MESH_OPACITY_TREES, top))
        traces.append(_box_edges(boxes, "trees", TREE_STYLE.edge, top))
    if scenario.crowns:
        traces.append(_crown_mesh(scenario.crowns, top))
    if scenario.obstacles:
        boxes = [o.box for o in scenario.obstacles]
        traces.append(
            _box_mesh(boxes, "obstacles", OBSTACLE_STYLE.face, MESH_OPACITY_OBSTACLES, top)
        )
        traces.append(_box_edges(boxes, "obstacles", OBSTACLE_STYLE.edge, top))
    # legend entries of per-step traces that colour points by value or may be empty
    keys = [
        ("targets found", FOUND_COLOUR, TARGET_SIZE, "targets"),
        ("not found", MISSED_COLOUR, TARGET_SIZE, "targets"),
        (CANDIDATES_LABEL, GRAPH_KEY_COLOUR, GRAPH_SIZE, "candidates"),
        (UNREACHABLE_LABEL, UNREACHABLE_COLOUR, UNREACHABLE_SIZE, "unreachable"),
    ]
    for name, colour, size, group in keys if world.n_targets else keys[2:]:
        traces.append(
            {
                "type": "scatter3d",
                "x": [None],
                "y": [None],
                "z": [None],
                "mode": "markers",
                "marker": {"color": colour, "size": size},
                "name": name,
                "legendgroup": group,
                "hoverinfo": "skip",
            }
        )
    return traces


def _box_mesh(
    boxes: Sequence[tuple[np.ndarray, np.ndarray]],
    name: str,
    colour: str,
    opacity: float,
    top: np.ndarray | float = 1.0,
) -> dict[str, Any]:
    """All ``boxes`` (clipped to the workspace ``[0, top]``) as one triangle mesh."""
    corners = np.concatenate(
        [_box_corners(np.clip(lo, 0.0, top), np.clip(hi, 0.0, top)) for lo, hi in boxes]
    )
    tri = np.asarray(_BOX_TRIANGLES)
    faces = np.concatenate([tri + 8 * k for k in range(len(boxes))])
    return _mesh(corners, faces, name, colour, opacity)


def _box_edges(
    boxes: Sequence[tuple[np.ndarray, np.ndarray]],
    name: str,
    colour: str,
    top: np.ndarray | float = 1.0,
) -> dict[str, Any]:
    """The boxes' 12 edges each, as one polyline with breaks (reads better than faces alone)."""
    points: list[np.ndarray | None] = []
    for lo, hi in boxes:
        corners = _box_corners(np.clip(lo, 0.0, top), np.clip(hi, 0.0, top))
        for a, b in _BOX_EDGES:
            points += [corners[a], corners[b], None]
    return {
        "type": "scatter3d",
        **_xyz(points),
        "mode": "lines",
        "line": {"color": colour, "width": EDGE_WIDTH},
        "name": name,
        "legendgroup": name,
        "showlegend": False,
        "hoverinfo": "skip",
    }


def _crown_mesh(crowns: Sequence[Crown], top: np.ndarray | float = 1.0) -> dict[str, Any]:
    """Ellipsoidal crowns (clipped to the workspace ``[0, top]``) as one coarse triangle mesh."""
    unit, tri = _unit_sphere()
    vertices = []
    faces = []
    for k, crown in enumerate(crowns):
        pts = np.asarray(crown.center) + unit * np.asarray(crown.radii)
        vertices.append(np.clip(pts, 0.0, top))
        faces.append(tri + k * unit.shape[0])
    return _mesh(
        np.concatenate(vertices),
        np.concatenate(faces),
        "crowns",
        TREE_STYLE.face,
        MESH_OPACITY_CROWNS,
    )


def _unit_sphere() -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere: vertices (north pole, rings, south pole) and its triangles."""
    az = np.linspace(0.0, 2.0 * math.pi, CROWN_AZIMUTH, endpoint=False)
    polar = np.linspace(0.0, math.pi, CROWN_RINGS + 2)[1:-1]
    ring = np.stack(
        [
            np.outer(np.sin(polar), np.cos(az)).ravel(),
            np.outer(np.sin(polar), np.sin(az)).ravel(),
            np.repeat(np.cos(polar), CROWN_AZIMUTH),
        ],
        axis=1,
    )
    vertices = np.concatenate([[[0.0, 0.0, 1.0]], ring, [[0.0, 0.0, -1.0]]])
    south = vertices.shape[0] - 1
    faces = []
    for j in range(CROWN_AZIMUTH):
        nxt = (j + 1) % CROWN_AZIMUTH
        faces.append((0, 1 + j, 1 + nxt))
        base = 1 + (CROWN_RINGS - 1) * CROWN_AZIMUTH
        faces.append((south, base + nxt, base + j))
        for r in range(CROWN_RINGS - 1):
            a, b = 1 + r * CROWN_AZIMUTH + j, 1 + r * CROWN_AZIMUTH + nxt
            c, d = a + CROWN_AZIMUTH, b + CROWN_AZIMUTH
            faces += [(a, c, d), (a, d, b)]
    return vertices, np.asarray(faces, dtype=np.int64)


def _mesh(
    vertices: np.ndarray, faces: np.ndarray, name: str, colour: str, opacity: float
) -> dict[str, Any]:
    """A plotly mesh3d trace with a legend entry."""
    return {
        "type": "mesh3d",
        "x": _rounded(vertices[:, 0]),
        "y": _rounded(vertices[:, 1]),
        "z": _rounded(vertices[:, 2]),
        "i": faces[:, 0].tolist(),
        "j": faces[:, 1].tolist(),
        "k": faces[:, 2].tolist(),
        "color": colour,
        "opacity": opacity,
        "flatshading": True,
        "name": name,
        "legendgroup": name,
        "showlegend": True,
        "hoverinfo": "name",
    }


def _path_traces(steps: Sequence[StepRecord]) -> list[dict[str, Any]]:
    """The whole flown path (faint, under the animated part), its start and its end."""
    poses = np.stack([s.pose for s in steps])
    traces = [
        {
            "type": "scatter3d",
            **_xyz(list(poses[:, :3])),
            "mode": "lines",
            "line": {"color": FULL_PATH_COLOUR, "width": FULL_PATH_WIDTH},
            "name": "whole path",
            "hoverinfo": "skip",
        }
    ]
    for name, pose, colour, symbol in (
        ("start", poses[0], START_COLOUR, "square"),
        ("end", poses[-1], END_COLOUR, "diamond"),
    ):
        traces.append(
            {
                "type": "scatter3d",
                **_xyz([pose[:3]]),
                "mode": "markers",
                "marker": {"color": colour, "size": ENDPOINT_SIZE, "symbol": symbol},
                "name": name,
                "hovertemplate": f"{name}<extra></extra>",
            }
        )
    return traces


def _curve_traces(steps: Sequence[StepRecord]) -> list[dict[str, Any]]:
    """% discovered against budget spent over the whole mission (the 2D subplot), and the
    candidates' colour key (one point outside the axes: plotly shows a colour bar only
    for a trace with data, and at some steps no candidate is in budget)."""
    curve = {
        "type": "scatter",
        "x": _rounded([s.budget_used for s in steps]),
        "y": _rounded([s.discovered_pct for s in steps]),
        "mode": "lines",
        "line": {"color": CURVE_COLOUR, "width": 2},
        "xaxis": "x",
        "yaxis": "y",
        "name": "% discovered",
        "showlegend": False,
        "hovertemplate": "budget %{x:.2f}: %{y:.1f}%<extra></extra>",
    }
    key = {
        "type": "scatter",
        "x": [OFF_AXES],
        "y": [OFF_AXES],
        "mode": "markers",
        "marker": {"color": [0.0], "coloraxis": "coloraxis"},
        "xaxis": "x",
        "yaxis": "y",
        "showlegend": False,
        "hoverinfo": "skip",
    }
    return [curve, key]


# -- per-step traces -------------------------------------------------------------------------
def _step_styles(world: World) -> list[dict[str, Any]]:
    """The per-step traces without what changes, in the order of :func:`_step_data`."""
    return [
        {
            "type": "scatter3d",
            **_xyz(list(world.targets)),
            "mode": "markers",
            # colour 1 = found, 0 = not yet: one small integer per target and frame
            "marker": {
                "cmin": 0,
                "cmax": 1,
                "colorscale": [list(c) for c in TARGET_COLOURSCALE],
                "size": TARGET_SIZE,
                "showscale": False,
            },
            "name": "targets",
            "legendgroup": "targets",
            "showlegend": False,
            "hoverinfo": "skip",
        },
        {
            "type": "scatter3d",
            "mode": "lines+markers",
            "line": {"color": PATH_COLOUR, "width": PATH_WIDTH},
            "marker": {"color": PATH_COLOUR, "size": WAYPOINT_SIZE},
            "name": "path so far",
            "hoverinfo": "skip",
        },
        {
            "type": "scatter3d",
            "mode": "lines",
            "line": {"color": YAW_COLOUR, "width": FRUSTUM_WIDTH},
            "name": "camera frustum",
            "hoverinfo": "skip",
        },
        {
            "type": "scatter3d",
            "mode": "markers",
            "marker": {"color": YAW_COLOUR, "size": POSE_SIZE, "symbol": "circle"},
            "name": "pose at step t",
            "hoverinfo": "skip",
        },
        {
            "type": "scatter3d",
            "mode": "markers",
            "marker": {"coloraxis": "coloraxis", "size": GRAPH_SIZE},
            "name": CANDIDATES_LABEL,
            "legendgroup": "candidates",
            "showlegend": False,
            "hovertemplate": "GP mean %{marker.color:.3f}<extra>candidate</extra>",
        },
        {
            "type": "scatter3d",
            "mode": "markers",
            "marker": {"color": UNREACHABLE_COLOUR, "size": UNREACHABLE_SIZE},
            "name": UNREACHABLE_LABEL,
            "legendgroup": "unreachable",
            "showlegend": False,
            "hoverinfo": "skip",
        },
        {
            "type": "scatter",
            "mode": "markers",
            "marker": {"color": YAW_COLOUR, "size": CURVE_MARKER_SIZE},
            "xaxis": "x",
            "yaxis": "y",
            "name": "step t",
            "showlegend": False,
            "hovertemplate": "step t: %{y:.1f}%<extra></extra>",
        },
    ]


def _step_data(record: MissionRecord, i: int) -> list[dict[str, Any]]:
    """What changes at step ``i``, one entry per trace of :func:`_step_styles`."""
    assert record.sensor is not None
    steps = record.steps
    step = steps[i]
    path = [s.pose[:3] for s in steps[: i + 1]]
    reach = step.reachable
    return [
        {"type": "scatter3d", "marker": {"color": step.discovered.astype(np.int8).tolist()}},
        {"type": "scatter3d", **_xyz(path)},
        {"type": "scatter3d", **_xyz(_frustum(step.pose, record.sensor))},
        {"type": "scatter3d", **_xyz([step.pose[:3]])},
        {
            "type": "scatter3d",
            **_xyz(list(step.positions[reach])),
            "marker": {"color": _rounded(step.value[reach])},
        },
        {"type": "scatter3d", **_xyz(list(step.positions[~reach]))},
        {
            "type": "scatter",
            "x": _rounded([step.budget_used]),
            "y": _rounded([step.discovered_pct]),
        },
    ]


def _camera_size(steps: Sequence[StepRecord]) -> tuple[int, int] | None:
    """``(width, height)`` of the recorded camera pictures; None when no step has one."""
    png = next((s.camera_png for s in steps if s.camera_png is not None), None)
    if png is None:
        return None
    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        return im.size


def _camera_style() -> dict[str, Any]:
    """The image trace of the camera picture (its source changes with the step)."""
    return {
        "type": "image",
        "xaxis": "x2",
        "yaxis": "y2",
        "name": CAMERA_LABEL,
        "hoverinfo": "skip",
    }


def _camera_data(step: StepRecord) -> dict[str, Any]:
    """Step ``step``'s camera picture as a data URI (a blank pixel for a step without)."""
    png = step.camera_png if step.camera_png is not None else _blank_png()
    return {"type": "image", "source": data_uri(png)}


def data_uri(png: bytes) -> str:
    """A PNG as a ``data:image/png;base64,...`` URI."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


@functools.cache
def _blank_png() -> bytes:
    """A 1 x 1 transparent PNG: the picture of a step without a camera image."""
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGBA", (1, 1), (0, 0, 0, 0)).save(buf, format="PNG")
    return buf.getvalue()


def _frustum(pose: np.ndarray, sensor: SensorConfig) -> list[np.ndarray | None]:
    """The camera's viewing pyramid at ``pose`` (level camera, depth = its range)."""
    x, y, z, yaw = (float(v) for v in pose)
    apex = np.array((x, y, z))
    forward = np.array((math.cos(yaw), math.sin(yaw), 0.0))
    right = np.array((math.sin(yaw), -math.cos(yaw), 0.0))
    up = np.array((0.0, 0.0, 1.0))
    th = math.tan(math.radians(sensor.fov_h_deg) / 2.0)
    tv = math.tan(math.radians(sensor.fov_v_deg) / 2.0)
    corners = [
        apex + sensor.max_range * (forward + sx * th * right + sy * tv * up)
        for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    ]
    points = [apex, *corners]
    return [None if k is None else points[k] for k in _FRUSTUM_TRAIL]


# -- layout -----------------------------------------------------------------------------------
def _layout(
    record: MissionRecord,
    heading: str,
    last_index: int,
    camera: tuple[int, int] | None = None,
) -> dict[str, Any]:
    """Scene, curve axes, colour axis, legend, play buttons and the step slider; and, for
    camera pictures of ``camera`` = ``(width, height)`` pixels, their axes and key."""
    scenario = record.world.scenario
    top = max(MIN_CURVE_TOP, CURVE_HEADROOM * max(s.discovered_pct for s in record.steps))
    el, az = math.radians(VIEW_ELEVATION), math.radians(VIEW_AZIMUTH)
    eye = {
        "x": round(CAMERA_DISTANCE * math.cos(el) * math.cos(az), DECIMALS),
        "y": round(CAMERA_DISTANCE * math.cos(el) * math.sin(az), DECIMALS),
        "z": round(CAMERA_DISTANCE * math.sin(el), DECIMALS),
    }
    n = len(record.steps)
    lo, hi = _value_range(record.steps)
    slider_steps = [
        {
            "method": "animate",
            "label": str(i),
            "args": [
                [str(i)],
                {"mode": "immediate", "frame": {"duration": 0, "redraw": True}}
                | {"transition": {"duration": 0}},
            ],
        }
        for i in range(n)
    ]
    scene_x = SCENE_DOMAIN_X if camera is None else CAMERA_SCENE_DOMAIN_X
    left_end = SCENE_DOMAIN_X[1] if camera is None else CAMERA_DOMAIN_X[1]
    layout: dict[str, Any] = {
        "title": {"text": _title(heading, record, last_index), "x": 0.02, "xanchor": "left"},
        "height": PAGE_HEIGHT_PX,
        "margin": {"l": 10, "r": 10, "t": 70, "b": 90},
        "uirevision": "mission",
        "scene": {
            "domain": {"x": list(scene_x), "y": [0.08, 1.0]},
            **_scene_axes(
                scenario.metric_scale, scenario.workspace.extent if scenario.is_metric else None
            ),
            "camera": {
                "eye": eye,
                "up": {"x": 0, "y": 0, "z": 1},
                "center": {"x": 0, "y": 0, "z": CAMERA_CENTRE_Z},
            },
            "uirevision": "mission",
        },
        "xaxis": {
            "domain": list(CURVE_DOMAIN_X),
            "anchor": "y",
            "range": [0.0, record.budget],
            "title": {"text": "budget spent"},
        },
        "yaxis": {
            "domain": list(CURVE_DOMAIN_Y),
            "anchor": "x",
            "range": [0.0, round(top, 2)],
            "title": {"text": "% discovered"},
        },
        "coloraxis": {
            "cmin": lo,
            "cmax": hi,
            "colorscale": [list(c) for c in GRAPH_COLOURSCALE],
            "colorbar": {
                "title": {"text": f"{GRAPH_VALUE_LABEL} of a candidate (best yaw)", "side": "top"},
                "orientation": "h",
                "x": round(sum(CURVE_DOMAIN_X) / 2, DECIMALS),
                "xanchor": "center",
                "y": COLOURBAR_Y,
                "yanchor": "top",
                "lenmode": "fraction",
                "len": round(CURVE_DOMAIN_X[1] - CURVE_DOMAIN_X[0], DECIMALS),
                "thickness": 12,
            },
        },
        "legend": {
            "x": CURVE_DOMAIN_X[0],
            "y": LEGEND_Y,
            "xanchor": "left",
            "yanchor": "top",
            "font": {"size": 11},
        },
        "updatemenus": [
            {
                "type": "buttons",
                "direction": "left",
                "x": 0.0,
                "y": 0.0,
                "xanchor": "left",
                "yanchor": "top",
                "pad": {"t": 30, "r": 10},
                "showactive": False,
                "buttons": [
                    {
                        "label": "▶ play",
                        "method": "animate",
                        "args": [None, _PLAY_ARGS | {"fromcurrent": True}],
                    },
                    {
                        "label": "from start",
                        "method": "animate",
                        "args": [[str(i) for i in range(n)], _PLAY_ARGS | {"mode": "immediate"}],
                    },
                    {
                        "label": "❚❚ pause",
                        "method": "animate",
                        "args": [[None], {"mode": "immediate", "frame": {"duration": 0}}],
                    },
                ],
            }
        ],
        "sliders": [
            {
                "active": last_index,
                "x": SLIDER_X,
                "len": round(left_end - SLIDER_X, DECIMALS),
                "y": 0.0,
                "yanchor": "top",
                "pad": {"t": 20},
                "currentvalue": {"prefix": "step ", "font": {"size": 12}},
                "steps": slider_steps,
            }
        ],
    }
    if camera is not None:
        layout.update(_camera_layout(*camera))
    return layout


def _camera_layout(width: int, height: int) -> dict[str, Any]:
    """Hidden axes holding the camera picture (pixels square, row 0 at the top), its
    title above and its key below."""
    hidden = {"showgrid": False, "zeroline": False, "showticklabels": False, "ticks": ""}
    centre = round(sum(CAMERA_DOMAIN_X) / 2, DECIMALS)
    return {
        "xaxis2": {
            **hidden,
            "domain": list(CAMERA_DOMAIN_X),
            "anchor": "y2",
            "range": [-0.5, width - 0.5],
            "constrain": "domain",
        },
        "yaxis2": {
            **hidden,
            "domain": list(CAMERA_DOMAIN_Y),
            "anchor": "x2",
            "range": [height - 0.5, -0.5],
            "scaleanchor": "x2",
            "constrain": "domain",
        },
        "annotations": [
            {
                "text": f"<b>{CAMERA_LABEL}</b>",
                "xref": "paper",
                "yref": "paper",
                "x": centre,
                "y": CAMERA_DOMAIN_Y[1],
                "xanchor": "center",
                "yanchor": "bottom",
                "showarrow": False,
                "font": {"size": 12},
            },
            {
                "text": CAMERA_KEY,
                "xref": "paper",
                "yref": "paper",
                "x": centre,
                "y": CAMERA_DOMAIN_Y[0],
                "xanchor": "center",
                "yanchor": "top",
                "showarrow": False,
                "align": "center",
                "font": {"size": 11},
            },
        ],
    }


def _scene_axes(
    metric_scale: Sequence[float] | None, extent: Sequence[float] | None = None
) -> dict[str, Any]:
    """Unit-cube axes, labelled in metres when the scenario has a metric scale; or the axes
    of a metric workspace of ``extent`` metres."""
    axes: dict[str, Any] = {}
    if extent is not None:
        longest = max(extent)
        for name, e in zip("xyz", extent, strict=True):
            axes[f"{name}axis"] = {"range": [0.0, float(e)], "title": {"text": f"{name} [m]"}}
        aspect = {
            name: round(max(e / longest, MIN_BOX_RATIO), DECIMALS)
            for name, e in zip("xyz", extent, strict=True)
        }
        return {**axes, "aspectmode": "manual", "aspectratio": aspect}
    ticks = np.linspace(0.0, 1.0, 6)
    if metric_scale is None:
        aspect = {"x": 1.0, "y": 1.0, "z": 1.0}
    else:
        longest = max(metric_scale)
        aspect = {
            name: round(max(s / longest, MIN_BOX_RATIO), DECIMALS)
            for name, s in zip("xyz", metric_scale, strict=True)
        }
    for d, name in enumerate("xyz"):
        axis: dict[str, Any] = {"range": [0.0, 1.0], "title": {"text": name}}
        if metric_scale is not None:
            axis["title"] = {"text": f"{name} [m]"}
            axis["tickvals"] = _rounded(ticks)
            axis["ticktext"] = [f"{v * metric_scale[d]:.3g}" for v in ticks]
        axes[f"{name}axis"] = axis
    return {**axes, "aspectmode": "manual", "aspectratio": aspect}


def _title(heading: str, record: MissionRecord, i: int) -> str:
    """The page title at step ``i``: heading, then % discovered and budget used so far."""
    step = record.steps[i]
    n_targets = step.discovered.shape[0]
    found = int(np.count_nonzero(step.discovered))
    budget = record.budget
    share = 100.0 * step.budget_used / budget if budget > 0 else 0.0
    world = record.world.scenario.name
    where = f"{world}  ·  " if world and world not in heading else ""
    detail = (
        f"{where}step {step.steps}/{record.steps[-1].steps}  ·  "
        f"{step.discovered_pct:.1f}% discovered ({found}/{n_targets})  ·  "
        f"budget {step.budget_used:.2f}/{budget:g} used ({share:.0f}%)"
    )
    return f"<b>{_escape(heading)}</b><br><span style='font-size:13px'>{_escape(detail)}</span>"


# -- helpers ----------------------------------------------------------------------------------
def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The 8 corners of a box; corner ``k`` takes ``hi`` on axis ``d`` when bit ``d`` is set."""
    return np.where(_CORNER_BITS == 1, hi, lo)


def _value_range(steps: Sequence[StepRecord]) -> tuple[float, float]:
    """One colour range for every step, so colours compare across the slider."""
    values = [s.value for s in steps if s.value.size]
    if not values:
        return 0.0, 1.0
    allv = np.concatenate(values)
    lo, hi = float(allv.min()), float(allv.max())
    if not hi > lo:
        hi = lo + 1.0
    return round(lo, DECIMALS), round(hi, DECIMALS)


def _rounded(values: Sequence[float] | np.ndarray) -> list[float]:
    """Plain floats rounded to :data:`DECIMALS` (short JSON text, no binary arrays)."""
    return [round(float(v), DECIMALS) for v in np.asarray(values, dtype=np.float64).ravel()]


def _xyz(points: Sequence[np.ndarray | None]) -> dict[str, list[float | None]]:
    """``x``, ``y``, ``z`` lists of ``points``; ``None`` entries break a line."""
    cols: dict[str, list[float | None]] = {"x": [], "y": [], "z": []}
    for p in points:
        for d, name in enumerate("xyz"):
            cols[name].append(None if p is None else round(float(p[d]), DECIMALS))
    return cols


def _merged(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``update`` merged in, nested dicts merged key by key (as plotly does)."""
    out = dict(base)
    for key, value in update.items():
        old = out.get(key)
        out[key] = (
            _merged(old, value) if isinstance(old, dict) and isinstance(value, dict) else value
        )
    return out


def _escape(text: str) -> str:
    """Escape text for plotly's HTML-like labels."""
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
