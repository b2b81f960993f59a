"""Evaluation layouts: seeded orchards unlike the training grid, to test planners on.

- ``clustered``: the trees stand in a few dense groves with wide empty gaps between them.
- ``rows``: the trees stand in straight parallel rows (one random direction per world),
  evenly spaced along each row, like a planted orchard with alleys between the rows.
- ``uneven``: trees of strongly varying width and height in clumps of one to a few,
  close together within a clump and further apart between clumps, so that the spacing
  varies as much as the sizes.

Each family is configured by its own config class around an :class:`OrchardConfig`
holding the conventions it shares with the random layout: the number of trees, their
size, the targets, the resolution, the side margin and the start pose. With the
defaults a world has as many trees and targets as a random one (so that the share of
targets discovered compares across families), every tree footprint keeps the random
layout's clearance from the workspace sides (which keeps the start corner free), and
the targets are placed on the tree surfaces exactly as in the random layout. A layout
that cannot be built (trees that do not fit) is a ValueError.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ipp3d.config import Config, require
from ipp3d.seeding import (
    CLUSTERED_ORCHARD_STREAM,
    ROWS_ORCHARD_STREAM,
    UNEVEN_ORCHARD_STREAM,
    stream,
)
from ipp3d.world.generate import OrchardConfig, _orchard, _place_targets
from ipp3d.world.pose import Pose
from ipp3d.world.scenario import Scenario, Tree

GROVE_TRIES = 100
"""Draws for one grove centre before the groves placed so far are drawn again."""
JAM_TRIES = 200
"""Failed draws in a row for one tree before the trees placed so far are placed again
(those of its grove in the clustered layout, all of them in the uneven one)."""
_PARALLEL_EPS = 1e-12
"""A row direction component below this counts as zero (the row is parallel to an axis)."""
_GAP_EPS = 1e-12
"""Rounding slack of a gap check (a tree placed right next to another meets it exactly)."""


def _centre_bounds(orchard: OrchardConfig, width: float) -> tuple[float, float]:
    """Where the centre of a tree of ``width`` may stand along x and y.

    Its footprint keeps the clearance of a random layout's trees from the sides.
    """
    lo = orchard.centre_margin + 0.5 * (width - orchard.tree_width)
    return lo, 1.0 - lo


def _footprint_gaps(centres: np.ndarray, widths: np.ndarray, i: int) -> np.ndarray:
    """Gap between the square footprint of tree ``i`` and those of trees ``0 .. i-1``.

    A negative gap is an overlap; the footprints are axis-aligned squares, so the gap is
    the Chebyshev distance of the centres less the two half widths.
    """
    dist = np.max(np.abs(centres[:i] - centres[i]), axis=1)
    return dist - 0.5 * (widths[:i] + widths[i])


def _split(n: int, parts: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` split into ``parts`` near-equal counts; random parts get the remainder."""
    counts = np.full(parts, n // parts)
    counts[rng.permutation(parts)[: n % parts]] += 1
    return counts


# -- clustered ------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ClusteredOrchardConfig(Config):
    """Parameters of the clustered layout: a few dense groves with gaps between them."""

    orchard: OrchardConfig = dataclasses.field(default_factory=OrchardConfig)
    """Trees, targets, resolution, side margin and start as in the random layout (its
    ``min_spacing`` and ``grid_centres`` are not used)."""
    n_groves: tuple[int, int] = (2, 3)
    """The number of groves is a uniform integer in this closed range; the trees are
    split between them as evenly as possible."""
    grove_area_per_tree: float = 0.009
    """Each grove is a disc of this area per tree it holds (a random layout has about
    0.03 per tree), lying inside the area where tree centres may stand."""
    grove_gap: float = 0.18
    """Smallest distance between the discs of two groves (the empty gaps between them)."""
    min_gap: float = 0.02
    """Smallest gap between two tree footprints (one voxel at resolution 50)."""

    def __post_init__(self) -> None:
        lo, hi = self.n_groves
        require(1 <= lo <= hi, "n_groves must satisfy 1 <= low <= high")
        require(self.grove_area_per_tree > 0, "grove_area_per_tree must be > 0")
        require(self.grove_gap >= 0, "grove_gap must be >= 0")
        require(self.min_gap > 0, "min_gap must be > 0")


def clustered_orchard(seed: int, config: ClusteredOrchardConfig | None = None) -> Scenario:
    """The clustered layout: trees scattered in discs around a few grove centres."""
    config = config or ClusteredOrchardConfig()
    orchard = config.orchard
    rng = np.random.default_rng(stream(seed, CLUSTERED_ORCHARD_STREAM))
    n_groves = int(rng.integers(config.n_groves[0], config.n_groves[1] + 1))
    sizes = _split(orchard.n_trees, n_groves, rng)
    radii = np.sqrt(sizes * config.grove_area_per_tree / math.pi)
    lo, hi = _centre_bounds(orchard, orchard.tree_width)
    groves = _grove_centres(radii, lo, hi, config.grove_gap, rng, orchard.max_layout_tries)
    centres = np.zeros((orchard.n_trees, 2))
    widths = np.full(orchard.n_trees, orchard.tree_width)
    placed, tries = 0, orchard.max_layout_tries
    for grove, radius, size in zip(groves, radii, sizes, strict=True):
        first, stuck = placed, 0
        while placed < first + size:
            if tries == 0:
                raise ValueError(
                    f"could not place {orchard.n_trees} trees {config.min_gap} apart "
                    f"in {n_groves} groves"
                )
            tries -= 1
            r, phi = radius * math.sqrt(rng.uniform()), rng.uniform(0.0, 2.0 * math.pi)
            centres[placed] = grove + r * np.array((math.cos(phi), math.sin(phi)))
            if np.all(_footprint_gaps(centres, widths, placed) >= config.min_gap):
                placed, stuck = placed + 1, 0
            elif (stuck := stuck + 1) == JAM_TRIES:
                placed, stuck = first, 0  # the grove's trees block the rest: start it again
    return _orchard(list(centres), rng, orchard, name=f"clustered-{seed}")


def _grove_centres(
    radii: np.ndarray, lo: float, hi: float, gap: float, rng: np.random.Generator, tries: int
) -> list[np.ndarray]:
    """Centres of discs of ``radii`` inside ``[lo, hi]^2``, at least ``gap`` apart."""
    if np.any(lo + radii > hi - radii):
        raise ValueError(f"a grove of radius {radii.max():.3f} does not fit in the workspace")
    while tries > 0:
        centres: list[np.ndarray] = []
        for r in radii:
            for _ in range(GROVE_TRIES):
                tries -= 1
                c = rng.uniform(lo + r, hi - r, size=2)
                if all(
                    np.linalg.norm(c - o) >= r + ro + gap
                    for o, ro in zip(centres, radii, strict=False)
                ):
                    centres.append(c)
                    break
            else:
                break
        if len(centres) == len(radii):
            return centres
    raise ValueError(f"could not place {len(radii)} groves {gap} apart")


# -- rows -----------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class RowsOrchardConfig(Config):
    """Parameters of the row layout: straight parallel rows of evenly spaced trees."""

    orchard: OrchardConfig = dataclasses.field(default_factory=OrchardConfig)
    """Trees, targets, resolution, side margin and start as in the random layout (its
    ``min_spacing`` and ``grid_centres`` are not used)."""
    n_rows: tuple[int, int] = (3, 6)
    """The number of rows is a uniform integer in this closed range, among the counts
    whose rows can hold all the trees in the world's row direction (rows across a
    diagonal are shorter, so fewer rows may not hold them)."""
    min_gap: float = 0.02
    """Smallest gap between two footprints, jitter included (one voxel at resolution
    50)."""
    jitter: float = 0.005
    """Each tree moves by up to this along x and y from its place in the row."""

    def __post_init__(self) -> None:
        lo, hi = self.n_rows
        require(1 <= lo <= hi, "n_rows must satisfy 1 <= low <= high")
        require(self.min_gap > 0, "min_gap must be > 0")
        require(self.jitter >= 0, "jitter must be >= 0")


def rows_orchard(seed: int, config: RowsOrchardConfig | None = None) -> Scenario:
    """The row layout: parallel rows across the workspace, trees evenly spaced in each.

    The rows are evenly spaced across the workspace in a random direction; each row
    spans the area where tree centres may stand and gets a share of the trees in
    proportion to its length, so that the spacing along the rows is about the same.
    """
    config = config or RowsOrchardConfig()
    orchard = config.orchard
    rng = np.random.default_rng(stream(seed, ROWS_ORCHARD_STREAM))
    theta = rng.uniform(0.0, math.pi)
    direction = np.array((math.cos(theta), math.sin(theta)))
    # Along the row, footprints are this far apart per unit of centre distance.
    chebyshev = float(np.max(np.abs(direction)))
    need = (orchard.tree_width + config.min_gap + 2.0 * config.jitter) / chebyshev
    layouts = {}
    for n in range(config.n_rows[0], config.n_rows[1] + 1):
        rows = _rows(n, direction, need, orchard)
        if rows is not None:
            layouts[n] = rows
    if not layouts:
        raise ValueError(
            f"{orchard.n_trees} trees do not fit in {config.n_rows[0]} to "
            f"{config.n_rows[1]} rows at {math.degrees(theta):.1f} degrees"
        )
    rows = layouts[int(rng.choice(sorted(layouts)))]
    centres = []
    for start, step, length, k in rows:
        for i in range(k):
            centres.append(start + (i + 0.5) * length / k * step)
    lo, hi = _centre_bounds(orchard, orchard.tree_width)
    shifts = rng.uniform(-config.jitter, config.jitter, size=(len(centres), 2))
    placed = np.clip(np.array(centres).reshape(-1, 2) + shifts, lo, hi)
    widths = np.full(len(placed), orchard.tree_width)
    for i in range(len(placed)):
        if np.any(_footprint_gaps(placed, widths, i) < config.min_gap):
            raise ValueError(f"the rows are too close for trees {config.min_gap} apart")
    return _orchard(list(placed), rng, orchard, name=f"rows-{seed}")


def _rows(
    n_rows: int, direction: np.ndarray, spacing: float, orchard: OrchardConfig
) -> list[tuple[np.ndarray, np.ndarray, float, int]] | None:
    """``n_rows`` evenly spaced rows along ``direction`` across the centres' square.

    Each row is ``(start point, unit direction, length, number of trees)``. The trees are
    split in proportion to the lengths (largest remainders first), no row holding more
    than fit at ``spacing``; None when the rows cannot hold all the trees.
    """
    lo, hi = _centre_bounds(orchard, orchard.tree_width)
    normal = np.array((-direction[1], direction[0]))
    middle = np.full(2, 0.5 * (lo + hi))
    half_width = 0.5 * (hi - lo) * float(np.sum(np.abs(direction)))
    segments = []
    for j in range(n_rows):
        point = middle + (-half_width + (j + 0.5) * 2.0 * half_width / n_rows) * normal
        s_lo, s_hi = -math.inf, math.inf
        for axis in range(2):
            if abs(direction[axis]) < _PARALLEL_EPS:
                continue
            a = (lo - point[axis]) / direction[axis]
            b = (hi - point[axis]) / direction[axis]
            s_lo, s_hi = max(s_lo, min(a, b)), min(s_hi, max(a, b))
        segments.append((point + s_lo * direction, max(0.0, s_hi - s_lo)))
    lengths = np.array([length for _, length in segments])
    capacity = np.floor(lengths / spacing).astype(np.int64)
    if capacity.sum() < orchard.n_trees:
        return None
    share = orchard.n_trees * lengths / lengths.sum()
    counts = np.minimum(np.floor(share).astype(np.int64), capacity)
    for _ in range(orchard.n_trees - int(counts.sum())):
        remainder = np.where(counts < capacity, share - counts, -np.inf)
        counts[int(np.argmax(remainder))] += 1
    return [
        (start, direction, float(length), int(k))
        for (start, length), k in zip(segments, counts, strict=True)
    ]


# -- uneven ---------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class UnevenOrchardConfig(Config):
    """Parameters of the uneven layout: trees of varying size at varying spacing."""

    orchard: OrchardConfig = dataclasses.field(default_factory=OrchardConfig)
    """Trees, targets, resolution, side margin and start as in the random layout; the
    side margin holds for the footprint of ``orchard.tree_width``, so a wider tree stands
    further in (``tree_width``, ``height_range``, ``min_spacing`` and ``grid_centres``
    are not used)."""
    width_range: tuple[float, float] = (0.03, 0.1)
    """Tree widths (the side of the square footprint) are uniform in this range."""
    height_range: tuple[float, float] = (0.1, 0.99)
    """Tree heights are uniform in this range."""
    clump_sizes: tuple[int, int] = (1, 3)
    """The trees stand in clumps of a uniform integer number of trees in this closed
    range (the last clump takes what is left); a clump of one is a tree alone."""
    min_gap: float = 0.02
    """Smallest gap between two footprints of one clump (one voxel at resolution 50)."""
    close_gap: float = 0.04
    """Each tree of a clump after its first stands next to an earlier one of the clump,
    leaving a gap uniform in ``[min_gap, close_gap]``."""
    spread_gap: float = 0.06
    """Smallest gap between the footprints of two clumps."""

    def __post_init__(self) -> None:
        w_lo, w_hi = self.width_range
        require(0 < w_lo <= w_hi < 1, "width_range must satisfy 0 < low <= high < 1")
        h_lo, h_hi = self.height_range
        require(0 < h_lo <= h_hi <= 1, "height_range must satisfy 0 < low <= high <= 1")
        lo, hi = _centre_bounds(self.orchard, w_hi)
        require(lo < hi, "width_range: the widest tree must fit inside the side margin")
        k_lo, k_hi = self.clump_sizes
        require(1 <= k_lo <= k_hi, "clump_sizes must satisfy 1 <= low <= high")
        require(self.min_gap > 0, "min_gap must be > 0")
        require(self.close_gap >= self.min_gap, "close_gap must be >= min_gap")
        require(self.spread_gap >= self.min_gap, "spread_gap must be >= min_gap")


def uneven_orchard(seed: int, config: UnevenOrchardConfig | None = None) -> Scenario:
    """The uneven layout: trees of random sizes, some next to others, some alone."""
    config = config or UnevenOrchardConfig()
    orchard = config.orchard
    rng = np.random.default_rng(stream(seed, UNEVEN_ORCHARD_STREAM))
    n = orchard.n_trees
    widths = rng.uniform(*config.width_range, size=n)
    heights = rng.uniform(*config.height_range, size=n)
    sizes: list[int] = []
    while sum(sizes) < n:
        sizes.append(int(rng.integers(config.clump_sizes[0], config.clump_sizes[1] + 1)))
    clump = np.repeat(np.arange(len(sizes)), sizes)[:n]
    firsts = np.searchsorted(clump, clump)  # the first tree of each tree's clump
    centres = np.zeros((n, 2))
    placed = stuck = 0
    for _ in range(orchard.max_layout_tries):
        if placed == n:
            break
        lo, hi = _centre_bounds(orchard, float(widths[placed]))
        first = int(firsts[placed])
        if placed == first:
            c = rng.uniform(lo, hi, size=2)
        else:
            j = int(rng.integers(first, placed))
            apart = 0.5 * (widths[j] + widths[placed])
            apart += rng.uniform(config.min_gap, config.close_gap)
            phi = rng.uniform(0.0, 2.0 * math.pi)
            offset = np.array((math.cos(phi), math.sin(phi)))
            # the footprints of trees j and ``placed`` are ``apart`` apart along x or y
            c = centres[j] + offset * apart / np.max(np.abs(offset))
        centres[placed] = c
        need = np.where(clump[:placed] == clump[placed], config.min_gap, config.spread_gap)
        if np.all((c >= lo) & (c <= hi)) and np.all(
            _footprint_gaps(centres, widths, placed) >= need - _GAP_EPS
        ):
            placed, stuck = placed + 1, 0
        elif (stuck := stuck + 1) == JAM_TRIES:
            placed, stuck = 0, 0  # the trees so far leave no room: start again
    if placed < n:
        raise ValueError(f"could not place {n} trees of widths up to {config.width_range[1]}")
    trees = tuple(
        Tree((float(c[0]), float(c[1])), float(w), float(h))
        for c, w, h in zip(centres, widths, heights, strict=True)
    )
    bare = Scenario(
        resolution=orchard.resolution,
        expected_targets=orchard.expected_targets,
        start=Pose.from_array(orchard.start),
        trees=trees,
        name=f"uneven-{seed}",
    )
    lo_t, hi_t = orchard.targets_range
    targets = _place_targets(bare, int(rng.integers(lo_t, hi_t + 1)), rng, orchard.fruit_min_height)
    return dataclasses.replace(bare, targets=targets)
