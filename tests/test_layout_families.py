"""The evaluation layouts (``clustered``, ``rows``, ``uneven``): seeded, valid, distinct."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from ipp3d.cli.main import main
from ipp3d.errors import ConfigError
from ipp3d.evaluation.runner import run_mission
from ipp3d.mission.config import MissionConfig
from ipp3d.planners.base import make_planner
from ipp3d.world import OrchardConfig, Scenario, World, make_scenario, world_family
from ipp3d.world.layouts import (
    ClusteredOrchardConfig,
    RowsOrchardConfig,
    UnevenOrchardConfig,
    clustered_orchard,
    rows_orchard,
    uneven_orchard,
)
from ipp3d.world.voxels import FREE, OCCUPIED, voxel_index

LAYOUTS = {
    "clustered": (clustered_orchard, ClusteredOrchardConfig),
    "rows": (rows_orchard, RowsOrchardConfig),
    "uneven": (uneven_orchard, UnevenOrchardConfig),
}
SEEDS = (1000, 1001, 1002, 1003)
"""Test-world seeds every layout property is checked on."""
ORCHARD = OrchardConfig()
CLEARANCE = ORCHARD.centre_margin - ORCHARD.tree_width / 2
"""Gap between a random layout's tree footprints and the workspace sides, at least."""
EPS = 1e-9
FACES = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, -1)])
"""From a target's voxel to the tree voxel it hangs on (beside it, or below it)."""


@functools.cache
def world(family: str, seed: int) -> Scenario:
    return make_scenario(family, seed)


def centres(scenario: Scenario) -> np.ndarray:
    return np.array([t.center for t in scenario.trees])


def nearest(points: np.ndarray) -> np.ndarray:
    """Distance from each point to its nearest other point."""
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def groups(points: np.ndarray, link: float) -> list[int]:
    """Sizes of the single-linkage groups: points closer than ``link`` share a group."""
    label = np.arange(len(points))
    close = np.linalg.norm(points[:, None] - points[None], axis=2) < link
    for _ in range(len(points)):
        label = np.array([label[close[i]].min() for i in range(len(points))])
    return sorted(np.bincount(label)[np.unique(label)].tolist(), reverse=True)


def rows_fit(points: np.ndarray, max_rows: int, spread: float) -> tuple[float, list] | None:
    """A direction along which the points lie on at most ``max_rows`` parallel lines.

    Returns ``(angle, rows)`` with each row the points' positions along the direction,
    or None. A line holds points whose offsets across the direction stay within
    ``spread`` of each other, and lines are separated by more than twice that.
    """
    for angle in np.deg2rad(np.arange(0.0, 180.0, 0.25)):
        along = np.array((math.cos(angle), math.sin(angle)))
        across = points @ np.array((-along[1], along[0]))
        order = np.argsort(across)
        cuts = np.flatnonzero(np.diff(across[order]) > 2 * spread) + 1
        lines = np.split(order, cuts)
        if len(lines) <= max_rows and all(np.ptp(across[ln]) <= spread for ln in lines):
            return float(angle), [np.sort(points[ln] @ along) for ln in lines]
    return None


@pytest.mark.parametrize("family", LAYOUTS)
def test_the_same_seed_gives_the_same_world_and_another_seed_another(family: str) -> None:
    generate, config_class = LAYOUTS[family]
    assert world_family(family).config_class is config_class
    made = world(family, 1000)
    assert made == generate(1000) == generate(1000, config_class())
    assert made.name == f"{family}-1000"
    for seed in SEEDS[1:]:
        other = world(family, seed)
        assert other != made
        assert not np.array_equal(centres(other), centres(made))


@pytest.mark.parametrize("family", LAYOUTS)
@pytest.mark.parametrize("seed", SEEDS)
def test_the_trees_and_targets_follow_the_random_layout_conventions(family: str, seed: int) -> None:
    scenario = world(family, seed)
    assert len(scenario.trees) == ORCHARD.n_trees
    lo_t, hi_t = ORCHARD.targets_range
    assert lo_t <= len(scenario.targets) <= hi_t
    assert scenario.expected_targets == ORCHARD.expected_targets
    assert scenario.resolution == ORCHARD.resolution
    assert tuple(scenario.start) == ORCHARD.start
    boxes = [t.box for t in scenario.trees]
    for lo, hi in boxes:
        assert np.all(lo[:2] >= CLEARANCE - EPS)
        assert np.all(hi[:2] <= 1 - CLEARANCE + EPS)
        assert 0 < hi[2] <= 1
    for i, (lo_a, hi_a) in enumerate(boxes):  # footprints never overlap
        for lo_b, hi_b in boxes[:i]:
            assert np.any(lo_a[:2] >= hi_b[:2]) or np.any(lo_b[:2] >= hi_a[:2])
    labels = World(scenario).labels
    start = voxel_index(np.array(scenario.start[:3]), scenario.resolution)
    assert labels[tuple(start)] == FREE
    voxels = voxel_index(scenario.targets, scenario.resolution)
    assert len(np.unique(voxels, axis=0)) == len(voxels)
    for v in voxels:  # every target hangs on the outside of a tree
        beside = np.clip(v + FACES, 0, scenario.resolution - 1)
        assert (labels[beside[:, 0], beside[:, 1], beside[:, 2]] == OCCUPIED).any()


def test_clustered_trees_stand_in_well_separated_groves() -> None:
    config = ClusteredOrchardConfig()
    link = config.grove_gap - 0.02
    ratios = []
    for seed in SEEDS:
        clustered, spread = centres(world("clustered", seed)), centres(world("random", seed))
        ratios.append(nearest(clustered).mean() / nearest(spread).mean())
        # linking trees closer than grove_gap finds the groves, each of three trees or more
        big = [size for size in groups(clustered, link) if size >= 3]
        assert len(big) >= config.n_groves[0]
        assert sum(big) == len(clustered)
        # a random layout does not split into such groups
        assert sum(size for size in groups(spread, link) if size >= 3) < len(spread)
    assert max(ratios) < 0.85
    assert np.mean(ratios) < 0.8


def test_rows_trees_stand_on_a_few_evenly_filled_parallel_lines() -> None:
    config = RowsOrchardConfig()
    spread = 2 * config.jitter * math.sqrt(2) + 0.01
    angles = set()
    for seed in SEEDS:
        fit = rows_fit(centres(world("rows", seed)), config.n_rows[1], spread)
        assert fit is not None, seed
        angle, rows = fit
        angles.add(round(angle, 2))
        assert len(rows) >= config.n_rows[0]
        for row in rows:  # evenly spaced along the row
            if len(row) >= 3:
                steps = np.diff(row)
                assert steps.max() - steps.min() <= 4 * config.jitter + 0.01
        # a random layout lies on no such lines
        assert rows_fit(centres(world("random", seed)), config.n_rows[1], spread) is None
    assert len(angles) > 1


def test_uneven_trees_vary_more_in_size_and_spacing_than_random_ones() -> None:
    config = UnevenOrchardConfig()

    def sizes(family: str) -> tuple[np.ndarray, np.ndarray]:
        trees = [t for seed in SEEDS for t in world(family, seed).trees]
        return np.array([t.width for t in trees]), np.array([t.height for t in trees])

    (w_uneven, h_uneven), (w_random, h_random) = sizes("uneven"), sizes("random")
    assert np.ptp(w_random) == 0
    assert np.std(w_uneven) > 0.015
    assert np.ptp(h_uneven) > np.ptp(h_random)
    volume_uneven, volume_random = w_uneven**2 * h_uneven, w_random**2 * h_random
    cv = [v.std() / v.mean() for v in (volume_uneven, volume_random)]
    assert cv[0] > 1.5 * cv[1]
    for seed in SEEDS:
        trees = world("uneven", seed).trees
        c, w = centres(world("uneven", seed)), np.array([t.width for t in trees])
        gap = np.max(np.abs(c[:, None] - c[None]), axis=2) - 0.5 * (w[:, None] + w[None])
        np.fill_diagonal(gap, np.inf)
        nearest_gap = gap.min(axis=1)
        assert nearest_gap.min() >= config.min_gap - EPS
        assert np.sum(nearest_gap <= config.close_gap + EPS) >= len(trees) // 2  # in clumps
        assert np.sum(nearest_gap >= config.spread_gap - EPS) >= 1  # alone


@pytest.mark.parametrize(
    ("config", "field"),
    [
        (lambda: ClusteredOrchardConfig(n_groves=(3, 2)), "n_groves"),
        (lambda: ClusteredOrchardConfig(grove_area_per_tree=0.0), "grove_area_per_tree"),
        (lambda: ClusteredOrchardConfig(min_gap=0.0), "min_gap"),
        (lambda: RowsOrchardConfig(n_rows=(0, 4)), "n_rows"),
        (lambda: RowsOrchardConfig(jitter=-0.01), "jitter"),
        (lambda: UnevenOrchardConfig(width_range=(0.1, 0.05)), "width_range"),
        (lambda: UnevenOrchardConfig(clump_sizes=(0, 2)), "clump_sizes"),
        (lambda: UnevenOrchardConfig(close_gap=0.01), "close_gap"),
        (lambda: UnevenOrchardConfig.from_dict({"orchard": {"n_trees": -1}}), "orchard.n_trees"),
        (lambda: RowsOrchardConfig.from_dict({"min_gap": "wide"}), "min_gap"),
    ],
)
def test_an_invalid_config_value_is_a_config_error_naming_the_field(config, field) -> None:
    with pytest.raises(ConfigError, match=rf"^{field}[: ]"):
        config()


@pytest.mark.parametrize(
    ("family", "config", "message"),
    [
        ("clustered", ClusteredOrchardConfig(orchard=OrchardConfig(n_trees=200)), "grove"),
        ("rows", RowsOrchardConfig(orchard=OrchardConfig(n_trees=200)), "do not fit"),
        (
            "uneven",
            UnevenOrchardConfig(orchard=OrchardConfig(n_trees=300, max_layout_tries=500)),
            "could not place 300 trees",
        ),
    ],
)
def test_a_layout_that_cannot_be_built_is_a_config_error(family: str, config, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        make_scenario(family, 0, config)


@pytest.mark.parametrize("family", LAYOUTS)
def test_a_config_of_another_family_is_refused(family: str) -> None:
    with pytest.raises(ConfigError, match=f"world family '{family}' is configured by a"):
        make_scenario(family, 0, OrchardConfig())


def test_the_layout_config_is_passed_on() -> None:
    few = OrchardConfig(n_trees=6, targets_range=(30, 30))
    assert len(make_scenario("clustered", 3, ClusteredOrchardConfig(orchard=few)).trees) == 6
    three = make_scenario("rows", 3, RowsOrchardConfig(orchard=few, n_rows=(3, 3)))
    fit = rows_fit(centres(three), 3, 0.03)
    assert fit is not None
    assert len(fit[1]) == 3
    assert len(three.targets) == 30
    narrow = make_scenario("uneven", 3, UnevenOrchardConfig(orchard=few, width_range=(0.04, 0.04)))
    assert {t.width for t in narrow.trees} == {0.04}
    assert len(narrow.trees) == 6


def test_a_random_mission_flies_a_clustered_world_without_collisions() -> None:
    scenario = make_scenario("clustered", 1000)
    assert scenario == world("clustered", 1000)
    result = run_mission(World(scenario), make_planner("random"), MissionConfig(budget=2.0))
    mission = result.mission
    assert mission.steps > 0
    assert 0 < mission.budget_used <= 2.0 + 1e-6
    assert mission.collisions == 0
    assert 0 <= mission.targets_found <= len(scenario.targets)


def test_the_world_command_writes_a_layout(tmp_path) -> None:
    out = tmp_path / "rows.json"
    assert main(["world", "--scenario", "rows", "--seed", "1000", "--out", str(out)]) == 0
    assert Scenario.load(out) == world("rows", 1000)
