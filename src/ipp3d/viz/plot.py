"""Pictures of missions: a 3D still of a finished mission and an animated GIF of its steps.

Both draw through :func:`draw_frame`, so a GIF frame and the still look alike. Rendering
uses :class:`matplotlib.figure.Figure` with the Agg canvas directly (never ``pyplot``), so
it holds no global state and is safe in worker threads and processes. Files are written
atomically: a reader never sees a half-written image.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from PIL import Image

from ipp3d.world.scenario import atomic_write_bytes

if TYPE_CHECKING:
    from mpl_toolkits.mplot3d.axes3d import Axes3D

    from ipp3d.evaluation.runner import MissionResult
    from ipp3d.mission.mission import Mission
    from ipp3d.world.world import World

# -- appearance ----------------------------------------------------------------------------
TREE_FACE = "#4f8f3a"
TREE_EDGE = "#2f5a22"
TREE_ALPHA = 0.16
OBSTACLE_FACE = "#8a6d5a"
OBSTACLE_EDGE = "#4d3b30"
OBSTACLE_ALPHA = 0.35
BOX_EDGE_WIDTH = 0.4

FOUND_COLOUR = "#1fa83a"
FOUND_EDGE = "#0b5a1a"
MISSED_COLOUR = "#b0b0b0"
FOUND_SIZE = 16.0
MISSED_SIZE = 5.0

PATH_COLOUR = "#1f5fbf"
PATH_WIDTH = 1.6
WAYPOINT_SIZE = 2.5
START_COLOUR = "#111111"
END_COLOUR = "#d62728"
START_SIZE = 70.0
END_SIZE = 110.0

YAW_COLOUR = "#e07b00"
YAW_ARROW_LENGTH = 0.035
"""Length of the yaw arrows in unit-cube coordinates."""
YAW_ARROW_HEAD = 0.35
"""Arrow head length as a fraction of the arrow."""
YAW_ARROW_WIDTH = 0.7
MAX_YAW_ARROWS = 80
"""At most this many yaw arrows along the path (evenly spaced, the last pose always)."""

GRAPH_COLOUR = "#7b3fa0"
GRAPH_SIZE = 18.0
GRAPH_EDGE_WIDTH = 0.8

VIEW_ELEVATION = 24.0
VIEW_AZIMUTH = -58.0
BOX_ZOOM = 0.92
"""Zoom of the 3D box inside its axes (mplot3d leaves generous margins by default)."""
MIN_BOX_ASPECT = 0.3
"""With a metric scale the box follows the real extents, but no side shorter than this."""
AXIS_LABEL_PAD = 2.0
TICK_LABEL_SIZE = 7.0
LEGEND_FONT_SIZE = 8.0
LEGEND_COLUMNS = 4
TITLE_SIZE = 12.0
SUBTITLE_SIZE = 9.0
SUPTITLE_Y = 0.975

STILL_SIZE_IN = (8.0, 7.0)
STILL_DPI = 120
FRAME_SIZE_IN = (6.0, 5.0)
FRAME_DPI = 80
AXES_RECT = (0.0, 0.09, 1.0, 0.83)
"""Axes position ``(left, bottom, width, height)`` in figure coordinates (legend below)."""
LEGEND_ANCHOR = (0.5, 0.005)

DEFAULT_MAX_FRAMES = 120
DEFAULT_FPS = 4.0
FINAL_FRAME_HOLD_S = 2.0
"""The last GIF frame stays this long before the loop restarts."""
GIF_COLOURS = 256

# Faces of a box as corner indices; corner k has bits (x, y, z) = (k & 1, k & 2, k & 4).
_BOX_FACES = (
    (0, 1, 3, 2),  # z min
    (4, 5, 7, 6),  # z max
    (0, 1, 5, 4),  # y min
    (2, 3, 7, 6),  # y max
    (0, 2, 6, 4),  # x min
    (1, 3, 7, 5),  # x max
)
_MS_PER_S = 1000.0


@dataclass(frozen=True)
class FrameState:
    """What one picture shows of a mission: a cheap snapshot, independent of the mission.

    Attributes:
        path: ``n x 4`` poses flown so far (x, y, z, yaw), the start included.
        discovered: bool mask over the world's targets.
        graph_nodes: ``m x 3`` distinct positions of the current graph's valid nodes.
        budget_used: cost spent so far; ``budget``: the mission's total budget.
        steps: actions executed so far.
    """

    path: np.ndarray
    discovered: np.ndarray
    graph_nodes: np.ndarray
    budget_used: float
    budget: float
    steps: int

    @classmethod
    def of(cls, mission: Mission) -> FrameState:
        """Snapshot the current state of ``mission`` (copies, so later steps don't leak in)."""
        graph = mission.graph
        nodes = graph.poses[graph.valid, :3]
        # every position carries every yaw: draw each position once
        nodes = np.unique(nodes, axis=0) if nodes.shape[0] else np.zeros((0, 3))
        return cls(
            path=np.array(mission.path, dtype=np.float64).reshape(-1, 4),
            discovered=mission.discovered.copy(),
            graph_nodes=nodes,
            budget_used=float(mission.budget_used),
            budget=float(mission.budget),
            steps=int(mission.steps),
        )

    @property
    def targets_found(self) -> int:
        """Number of targets discovered."""
        return int(np.count_nonzero(self.discovered))

    @property
    def discovered_pct(self) -> float:
        """Percentage of the targets discovered (0 for a world without targets)."""
        n = self.discovered.shape[0]
        return 100.0 * self.targets_found / n if n else 0.0


def plot_mission(result: MissionResult, path: Path, title: str | None = None) -> None:
    """Save a 3D PNG of a finished mission: world, found targets, flown path, last graph.

    ``title`` (typically the planner's name) heads the picture; the subtitle gives the
    discovered percentage and the budget used.
    """
    mission = result.mission
    fig = Figure(figsize=STILL_SIZE_IN, dpi=STILL_DPI)
    FigureCanvasAgg(fig)
    draw_frame(fig, mission.world, FrameState.of(mission), title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=STILL_DPI)
    atomic_write_bytes(Path(path), buf.getvalue())


class MissionAnimator:
    """Records a mission step by step and writes it as an animated GIF.

    Pass :meth:`capture` as ``on_step`` to :func:`ipp3d.evaluation.runner.run_mission`;
    each call stores a small :class:`FrameState`, and :meth:`save_gif` renders them (at
    most ``max_frames``, evenly subsampled, the last one always kept).
    """

    def __init__(
        self, world: World, title: str | None = None, max_frames: int = DEFAULT_MAX_FRAMES
    ) -> None:
        if max_frames < 1:
            raise ValueError(f"max_frames must be >= 1, got {max_frames}")
        self.world = world
        self.title = title
        self.max_frames = max_frames
        self.states: list[FrameState] = []

    def capture(self, mission: Mission) -> None:
        """Record the mission's current state (call after every step)."""
        if mission.world is not self.world:
            raise ValueError("capture: the mission flies in a different world than the animator")
        self.states.append(FrameState.of(mission))

    def frame_indices(self) -> list[int]:
        """Indices of the captures that become frames: all, or an even subsample."""
        n = len(self.states)
        if n <= self.max_frames:
            return list(range(n))
        if self.max_frames == 1:
            return [n - 1]
        picks = np.linspace(0, n - 1, self.max_frames).round().astype(np.int64)
        return sorted({int(i) for i in picks} | {n - 1})

    def save_gif(self, path: Path, fps: float = DEFAULT_FPS) -> None:
        """Render the captured frames and write them as a looping GIF at ``path``."""
        if not self.states:
            raise ValueError("save_gif: nothing captured yet")
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        fig = Figure(figsize=FRAME_SIZE_IN, dpi=FRAME_DPI)
        canvas = FigureCanvasAgg(fig)
        images = []
        for i in self.frame_indices():
            fig.clear()
            draw_frame(fig, self.world, self.states[i], self.title)
            canvas.draw()
            images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())).convert("RGB"))
        # one palette for all frames (from the fullest, the last) avoids colour flicker
        palette = images[-1].quantize(colors=GIF_COLOURS, method=Image.Quantize.MEDIANCUT)
        frames = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
        step_ms = _MS_PER_S / fps
        durations = [round(step_ms)] * (len(frames) - 1)
        durations.append(round(max(step_ms, _MS_PER_S * FINAL_FRAME_HOLD_S)))
        buf = io.BytesIO()
        frames[0].save(
            buf,
            format="GIF",
            save_all=True,
            append_images=frames[1:],
            duration=durations,
            loop=0,
            optimize=False,
        )
        atomic_write_bytes(Path(path), buf.getvalue())


# -- drawing ---------------------------------------------------------------------------------
def draw_frame(fig: Figure, world: World, state: FrameState, title: str | None = None) -> None:
    """Draw one mission picture into an empty figure (shared by the still and the GIF)."""
    scenario = world.scenario
    ax: Axes3D = fig.add_axes(AXES_RECT, projection="3d", computed_zorder=False)
    _setup_axes(ax, scenario.metric_scale)
    handles: list[Patch | Line2D] = []

    if scenario.trees:
        _draw_boxes(ax, [t.box for t in scenario.trees], TREE_FACE, TREE_EDGE, TREE_ALPHA)
        handles.append(_box_handle(TREE_FACE, TREE_EDGE, TREE_ALPHA, "trees"))
    if scenario.obstacles:
        boxes = [o.box for o in scenario.obstacles]
        _draw_boxes(ax, boxes, OBSTACLE_FACE, OBSTACLE_EDGE, OBSTACLE_ALPHA)
        handles.append(_box_handle(OBSTACLE_FACE, OBSTACLE_EDGE, OBSTACLE_ALPHA, "obstacles"))

    targets = world.targets
    if targets.shape[0]:
        found = state.discovered
        missed = targets[~found]
        hit = targets[found]
        ax.scatter(*missed.T, s=MISSED_SIZE, c=MISSED_COLOUR, depthshade=False, linewidths=0)
        ax.scatter(
            *hit.T, s=FOUND_SIZE, c=FOUND_COLOUR, edgecolors=FOUND_EDGE, linewidths=0.4,
            depthshade=False,
        )  # fmt: skip
        handles.append(_marker_handle("o", FOUND_COLOUR, f"targets found ({hit.shape[0]})"))
        handles.append(
            _marker_handle("o", MISSED_COLOUR, f"not found ({missed.shape[0]})", small=True)
        )

    if state.graph_nodes.shape[0]:
        ax.scatter(
            *state.graph_nodes.T, s=GRAPH_SIZE, facecolors="none", edgecolors=GRAPH_COLOUR,
            linewidths=GRAPH_EDGE_WIDTH, depthshade=False,
        )  # fmt: skip
        handles.append(
            Line2D(
                [],
                [],
                ls="none",
                marker="o",
                mfc="none",
                mec=GRAPH_COLOUR,
                label=f"graph nodes ({state.graph_nodes.shape[0]})",
            )  # fmt: skip
        )

    handles += _draw_path(ax, state.path)
    fig.legend(
        handles=handles, loc="lower center", bbox_to_anchor=LEGEND_ANCHOR, ncol=LEGEND_COLUMNS,
        fontsize=LEGEND_FONT_SIZE, frameon=False, handletextpad=0.4, columnspacing=1.2,
    )  # fmt: skip
    heading = title or scenario.name or "mission"
    fig.suptitle(heading, fontsize=TITLE_SIZE, fontweight="bold", y=SUPTITLE_Y)
    ax.set_title(_subtitle(world, state), fontsize=SUBTITLE_SIZE)


def _subtitle(world: World, state: FrameState) -> str:
    parts = []
    if world.scenario.name:
        parts.append(world.scenario.name)
    parts.append(
        f"{state.discovered_pct:.1f}% discovered ({state.targets_found}/{world.n_targets})"
    )
    pct_budget = 100.0 * state.budget_used / state.budget if state.budget > 0 else 0.0
    parts.append(f"budget {state.budget_used:.2f}/{state.budget:g} used ({pct_budget:.0f}%)")
    parts.append(f"{state.steps} steps")
    return "  ·  ".join(parts)


def _setup_axes(ax: Axes3D, metric_scale: Sequence[float] | None) -> None:
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, 1.0)
    ax.set_zlim(0.0, 1.0)
    ax.view_init(elev=VIEW_ELEVATION, azim=VIEW_AZIMUTH)
    axes = (ax.xaxis, ax.yaxis, ax.zaxis)
    setters = (ax.set_xlabel, ax.set_ylabel, ax.set_zlabel)
    if metric_scale is None:
        aspect: tuple[float, float, float] = (1.0, 1.0, 1.0)
        for name, set_label in zip("xyz", setters, strict=True):
            set_label(name, labelpad=AXIS_LABEL_PAD)
    else:
        top = max(metric_scale)
        a = [max(s / top, MIN_BOX_ASPECT) for s in metric_scale]
        aspect = (a[0], a[1], a[2])
        for name, set_label, axis, scale in zip("xyz", setters, axes, metric_scale, strict=True):
            set_label(f"{name} [m]", labelpad=AXIS_LABEL_PAD)
            axis.set_major_formatter(FuncFormatter(_metre_formatter(scale)))
    ax.set_box_aspect(aspect, zoom=BOX_ZOOM)
    ax.tick_params(labelsize=TICK_LABEL_SIZE, pad=0)


def _metre_formatter(scale: float):
    """Tick formatter showing unit-cube coordinate ``v`` as ``v * scale`` metres."""

    def fmt(value: float, _pos: int | None) -> str:
        return f"{value * scale:.3g}"

    return fmt


def _draw_boxes(
    ax: Axes3D,
    boxes: Sequence[tuple[np.ndarray, np.ndarray]],
    face: str,
    edge: str,
    alpha: float,
) -> None:
    polys = []
    for lo, hi in boxes:
        lo = np.clip(lo, 0.0, 1.0)
        hi = np.clip(hi, 0.0, 1.0)
        corners = np.array(
            [[(hi if k & b else lo)[d] for d, b in enumerate((1, 2, 4))] for k in range(8)]
        )
        polys += [corners[list(f)] for f in _BOX_FACES]
    ax.add_collection3d(
        Poly3DCollection(
            polys, facecolors=face, edgecolors=edge, linewidths=BOX_EDGE_WIDTH, alpha=alpha
        )
    )


def _draw_path(ax: Axes3D, path: np.ndarray) -> list[Patch | Line2D]:
    """The flown path with start/end markers and yaw arrows; returns legend handles."""
    if path.shape[0] == 0:
        return []
    xyz = path[:, :3]
    handles: list[Patch | Line2D] = []
    if path.shape[0] > 1:
        ax.plot(*xyz.T, color=PATH_COLOUR, lw=PATH_WIDTH, marker="o", ms=WAYPOINT_SIZE)
        handles.append(Line2D([], [], color=PATH_COLOUR, lw=PATH_WIDTH, label="path"))
    n = path.shape[0]
    picks = np.unique(np.linspace(0, n - 1, min(n, MAX_YAW_ARROWS)).round().astype(np.int64))
    yaw = path[picks, 3]
    ax.quiver(
        *xyz[picks].T, np.cos(yaw), np.sin(yaw), np.zeros_like(yaw), length=YAW_ARROW_LENGTH,
        arrow_length_ratio=YAW_ARROW_HEAD, color=YAW_COLOUR, linewidths=YAW_ARROW_WIDTH,
    )  # fmt: skip
    handles.append(Line2D([], [], color=YAW_COLOUR, lw=YAW_ARROW_WIDTH * 2, label="camera yaw"))
    ax.scatter(*xyz[0], s=START_SIZE, marker="^", c=START_COLOUR, depthshade=False)
    ax.scatter(
        *xyz[-1], s=END_SIZE, marker="*", c=END_COLOUR, edgecolors="k", linewidths=0.5,
        depthshade=False,
    )  # fmt: skip
    handles.append(_marker_handle("^", START_COLOUR, "start"))
    handles.append(_marker_handle("*", END_COLOUR, "current" if n > 1 else "start/current"))
    return handles


def _box_handle(face: str, edge: str, alpha: float, label: str) -> Patch:
    # opaque-ish swatch: a 0.16-alpha patch is barely visible in a legend
    return Patch(facecolor=face, edgecolor=edge, alpha=math.sqrt(alpha), label=label)


def _marker_handle(marker: str, colour: str, label: str, small: bool = False) -> Line2D:
    return Line2D([], [], ls="none", marker=marker, color=colour, ms=4 if small else 7, label=label)
