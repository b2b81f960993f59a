"""Draw the orchard layouts from above: one panel per world family, one seed.

Each panel shows the workspace (the unit square), every tree footprint to scale coloured
by the tree's height, the targets and the start pose. Writes ``docs/images/layouts.png``
by default::

    .venv/bin/python scripts/layouts_figure.py            # seed 1000
    .venv/bin/python scripts/layouts_figure.py --seed 7 --out out/layouts.png
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from ipp3d.io import atomic_write_bytes
from ipp3d.world import Scenario, make_scenario

FAMILIES = ("random", "clustered", "rows", "uneven")
"""The families drawn, one panel each, left to right."""
DEFAULT_SEED = 1000
"""The first test-world seed of the benchmark protocol."""
DEFAULT_OUT = Path(__file__).resolve().parents[1] / "docs" / "images" / "layouts.png"
"""Where the figure goes unless ``--out`` says otherwise."""
PANEL_INCHES = 3.2
"""Side of one panel."""
DPI = 120
"""Resolution of the written picture."""
COLORMAP = "YlGn"
"""Tree heights, from short (light) to tall (dark)."""
TARGET_SIZE = 2.0
"""Marker area of a target (points squared)."""


def draw(ax, scenario: Scenario, title: str, norm: Normalize) -> None:
    """One layout from above on ``ax``."""
    cmap = colormaps[COLORMAP]
    for tree in scenario.trees:
        h = tree.width / 2.0
        cx, cy = tree.center
        ax.add_patch(
            Rectangle(
                (cx - h, cy - h),
                tree.width,
                tree.width,
                facecolor=cmap(norm(tree.height)),
                edgecolor="darkgreen",
                linewidth=0.5,
            )
        )
    if len(scenario.targets):
        ax.scatter(scenario.targets[:, 0], scenario.targets[:, 1], s=TARGET_SIZE, c="crimson", lw=0)
    start = scenario.start
    ax.plot([start.x], [start.y], marker="^", color="royalblue", markersize=7, clip_on=False)
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, 1.0)
    ax.set_aspect("equal")
    ax.set_xticks([0.0, 0.5, 1.0])
    ax.set_yticks([0.0, 0.5, 1.0])
    ax.set_title(f"{title} ({len(scenario.trees)} trees, {len(scenario.targets)} targets)")


def figure(seed: int) -> bytes:
    """The PNG bytes of the four layouts of ``seed``."""
    fig = Figure(
        figsize=(PANEL_INCHES * len(FAMILIES) + 1.0, PANEL_INCHES + 0.6), layout="constrained"
    )
    FigureCanvasAgg(fig)
    norm = Normalize(0.0, 1.0)
    axes = fig.subplots(1, len(FAMILIES))
    for ax, family in zip(axes, FAMILIES, strict=True):
        draw(ax, make_scenario(family, seed), family, norm)
        ax.title.set_fontsize("small")
    fig.colorbar(ScalarMappable(norm=norm, cmap=colormaps[COLORMAP]), ax=axes, label="tree height")
    fig.suptitle(f"Orchard layouts from above, seed {seed} (red: targets, blue: start)")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    return buffer.getvalue()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help="world seed")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="PNG file to write")
    args = parser.parse_args(argv)
    atomic_write_bytes(args.out, figure(args.seed))
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
