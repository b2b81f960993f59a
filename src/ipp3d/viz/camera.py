"""Pictures of what the rendered camera saw: its range image, apple pixels and detections.

A frame picture shows the range image in metres (grey, near is bright; black: no return)
with the pixels of every apple tinted red, and a marker on each detection (a circle for
one that matched a true apple, a cross for a false one). :func:`save_frame_png` writes it
as a titled PNG file (atomically); :func:`frame_thumbnail_png` returns the bare picture,
no larger than a given side, as PNG bytes (the mission page embeds these).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from ipp3d.io import atomic_write_bytes
from ipp3d.sensing.rendered import Frame

FRAME_DPI = 100
"""Resolution of a frame picture (dots per inch of a 4 x 4 inch figure)."""
FRAME_INCHES = 4.0
"""Side of a frame picture file's figure."""
APPLE_TINT = (1.0, 0.15, 0.1)
"""Colour blended over the pixels that show an apple."""
APPLE_ALPHA = 0.7
"""Weight of :data:`APPLE_TINT` over the range image on apple pixels."""
DETECTION_COLOUR = "yellow"
FALSE_DETECTION_COLOUR = "cyan"
MARKER_SIZE = 60.0
"""Area (points squared) of a detection marker in a frame picture file."""
THUMBNAIL_MARKER_SIZE = 30.0
"""Area (points squared) of a detection marker in a thumbnail (about 8 pixels across)."""


def frame_rgb(frame: Frame) -> np.ndarray:
    """The frame as an ``H x W x 3`` float image (range grey, apples tinted)."""
    rng = frame.range_m
    finite = np.isfinite(rng)
    grey = np.zeros(rng.shape)
    if finite.any():
        lo, hi = float(rng[finite].min()), float(rng[finite].max())
        grey[finite] = 1.0 - 0.8 * (rng[finite] - lo) / max(hi - lo, 1e-9)
    rgb = np.repeat(grey[..., None], 3, axis=2)
    apple = frame.instance >= 0
    rgb[apple] = (1 - APPLE_ALPHA) * rgb[apple] + APPLE_ALPHA * np.array(APPLE_TINT)
    return rgb


def draw_frame(
    ax: Axes, frame: Frame, marker_size: float = MARKER_SIZE, legend: bool = True
) -> None:
    """Draw the frame picture (image and detection markers) into ``ax``, axes hidden."""
    height, width = frame.range_m.shape
    ax.imshow(frame_rgb(frame), interpolation="nearest")
    det = frame.detections_px
    if len(det):
        ok = ~frame.false
        ax.scatter(
            det[ok, 1] - 0.5,
            det[ok, 0] - 0.5,
            s=marker_size,
            facecolors="none",
            edgecolors=DETECTION_COLOUR,
            label="detection",
        )
        ax.scatter(
            det[~ok, 1] - 0.5,
            det[~ok, 0] - 0.5,
            s=marker_size,
            marker="x",
            c=FALSE_DETECTION_COLOUR,
            label="false detection",
        )
        if legend:
            ax.legend(loc="lower right", fontsize=7)
    ax.set_xlim(-0.5, width - 0.5)
    ax.set_ylim(height - 0.5, -0.5)
    ax.set_axis_off()


def save_frame_png(frame: Frame, path: Path | str, title: str = "") -> None:
    """Write one frame picture to ``path`` (PNG)."""
    fig = Figure(figsize=(FRAME_INCHES, FRAME_INCHES))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw_frame(ax, frame)
    ax.set_title(title, fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=FRAME_DPI)
    atomic_write_bytes(Path(path), buf.getvalue())


def thumbnail_size(frame: Frame, max_side: int) -> tuple[int, int]:
    """``(width, height)`` in pixels of :func:`frame_thumbnail_png`'s picture: the camera's
    image size, scaled down (aspect kept) so that neither side exceeds ``max_side``."""
    if max_side < 1:
        raise ValueError(f"max_side must be >= 1, got {max_side}")
    height, width = frame.range_m.shape
    scale = min(1.0, max_side / max(width, height))
    return max(1, round(width * scale)), max(1, round(height * scale))


def frame_thumbnail_png(
    frame: Frame, max_side: int, marker_size: float = THUMBNAIL_MARKER_SIZE
) -> bytes:
    """The frame picture alone (no title, legend or margin) as PNG bytes, of
    :func:`thumbnail_size` pixels."""
    width, height = thumbnail_size(frame, max_side)
    fig = Figure(figsize=(width / FRAME_DPI, height / FRAME_DPI), dpi=FRAME_DPI)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    draw_frame(ax, frame, marker_size, legend=False)
    ax.set_aspect("auto")  # the figure has the image's shape: fill it to the last pixel
    canvas.draw()
    rgb = np.asarray(canvas.buffer_rgba())[..., :3]
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG", optimize=True)
    return buf.getvalue()
