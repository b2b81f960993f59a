"""The see-through voxel-pyramid sensor: its exact voxel set, yaw, labels and targets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipp3d.belief import BeliefMap
from ipp3d.sensing import Camera, PyramidSensor, SensorConfig
from ipp3d.sensing.pyramid import pyramid_depth, pyramid_offsets
from ipp3d.world import Pose, Scenario, Tree, World
from ipp3d.world.voxels import FREE, OCCUPIED, TARGET, UNKNOWN

RES = 50
PYRAMID = SensorConfig(model="pyramid")
EYE_VOXEL = (20, 25, 25)


def _v(i: int) -> float:
    """Centre coordinate of voxel ``i`` at resolution 50."""
    return (i + 0.5) / RES


EYE = tuple(_v(i) for i in EYE_VOXEL)


def _scene(targets, trees=(), resolution: int = RES) -> World:
    return World(
        Scenario(
            resolution=resolution,
            expected_targets=10,
            start=Pose(*EYE, 0.0),
            trees=tuple(trees),
            targets=np.asarray(targets, dtype=float).reshape(-1, 3),
        )
    )


def _shoot(world: World, pose: Pose, config: SensorConfig = PYRAMID):
    belief = BeliefMap(world.resolution).labels
    sensor = PyramidSensor(config, world) if config.model == "pyramid" else Camera(config, world)
    reading = sensor.observe(pose, belief)
    return reading, belief


def _as_set(offsets: np.ndarray) -> set[tuple[int, int, int]]:
    return {tuple(int(c) for c in row) for row in offsets}


def _brute_force(depth: int) -> set[tuple[int, int, int]]:
    """The union of the boxes, box by box."""
    out = set()
    for d in range(depth + 1):
        for f in range((2 * d) // 3, d + 1):
            for lat in range(-d, d + 1):
                for v in range(-d, d + 1):
                    out.add((f, lat, v))
    return out


def test_voxel_set_has_3836_voxels_at_resolution_50():
    sensor = PyramidSensor(PYRAMID, _scene([]))
    assert sensor.depth == 11
    assert sensor.offsets.shape == (3836, 3)
    assert _as_set(sensor.offsets) == _brute_force(11)
    # at yaw 0 forward is +x and lateral is +y: the grid offsets are the set itself
    assert _as_set(sensor.offsets_for(0.0)) == _as_set(sensor.offsets)
    # and a shot in the middle of an empty grid observes exactly that many voxels
    reading, belief = _shoot(_scene([]), Pose(*EYE, 0.0))
    assert reading.visible.size == 0
    assert np.count_nonzero(belief != UNKNOWN) == 3836


@pytest.mark.parametrize("depth", [0, 1, 2, 5])
def test_small_pyramids_match_the_union_of_boxes(depth):
    assert _as_set(pyramid_offsets(depth)) == _brute_force(depth)
    assert len(pyramid_offsets(depth)) == len(_brute_force(depth))


def test_depth_follows_range_and_resolution():
    assert pyramid_depth(0.24, 50) == 11
    assert pyramid_depth(0.24, 100) == 23
    assert pyramid_depth(0.1, 50) == 4
    assert pyramid_depth(0.01, 50) == 0  # never negative: the robot's own voxel
    world = _scene([], resolution=100)
    assert PyramidSensor(PYRAMID, world).offsets.shape[0] == len(_brute_force(23))


def test_yaw_quarter_turns_rotate_the_same_set():
    sensor = PyramidSensor(PYRAMID, _scene([]))
    base = sensor.offsets_for(0.0)
    x, y, z = base[:, 0], base[:, 1], base[:, 2]
    turned = {
        math.pi / 2: np.stack([-y, x, z], axis=1),
        math.pi: np.stack([-x, -y, z], axis=1),
        3 * math.pi / 2: np.stack([y, -x, z], axis=1),
    }
    for yaw, expected in turned.items():
        assert _as_set(sensor.offsets_for(yaw)) == _as_set(expected), yaw
    # yaw is circular
    assert _as_set(sensor.offsets_for(2 * math.pi)) == _as_set(base)
    assert _as_set(sensor.offsets_for(-math.pi / 2)) == _as_set(turned[3 * math.pi / 2])


def test_other_yaws_round_the_rotated_offsets():
    sensor = PyramidSensor(PYRAMID, _scene([]))
    diagonal = sensor.offsets_for(math.pi / 4)
    assert len(_as_set(diagonal)) == diagonal.shape[0] <= 3836
    c = math.cos(math.pi / 4)
    f, lat = sensor.offsets[:, 0], sensor.offsets[:, 1]
    expected = np.stack(
        [np.rint(c * (f - lat)), np.rint(c * (f + lat)), sensor.offsets[:, 2]], axis=1
    )
    assert _as_set(diagonal) == _as_set(expected.astype(np.int64))
    # the axis voxel 11 ahead is at about (7.8, 7.8): voxel (8, 8)
    assert (8, 8, 0) in _as_set(diagonal)


def test_exact_extent_of_the_pyramid():
    i, j, k = EYE_VOXEL
    # (f, l, v) is in the set when floor(2 m / 3) <= f for m = max(f, |l|, |v|) <= 11
    inside = [(11, 0, 0), (11, 11, 11), (11, -11, 11), (3, 5, 0), (1, 1, 1), (7, 0, -11)]
    inside += [(0, 1, -1), (6, 10, 0)]
    outside = [(12, 0, 0), (3, 6, 0), (7, 0, 12), (-1, 0, 0), (0, 2, 0), (6, 11, 0)]
    targets = [[_v(i + f), _v(j + lat), _v(k + v)] for f, lat, v in inside + outside]
    world = _scene(targets)
    reading, _ = _shoot(world, Pose(*EYE, 0.0))
    assert sorted(reading.visible.tolist()) == list(range(len(inside)))
    # turned a quarter to +y, "forward" is +y and "lateral" is -x
    reading, _ = _shoot(world, Pose(*EYE, math.pi / 2))
    assert 0 not in reading.visible.tolist()


def test_sees_through_a_tree():
    tree = Tree((0.51, 0.51), 0.06, 0.8)  # voxels x 24..26, y 24..26, z 0..39
    target = [_v(29), _v(25), _v(25)]  # behind the tree, 9 voxels ahead
    world = _scene([target], trees=[tree])
    assert world.labels[24, 25, 25] == OCCUPIED
    assert world.labels[26, 25, 25] == OCCUPIED
    pose = Pose(*EYE, 0.0)
    # the occluding camera cannot see it ...
    reading, _ = _shoot(world, pose, SensorConfig())
    assert reading.visible.tolist() == []
    # ... the pyramid does, and labels the inside of the crown and the space behind it
    reading, belief = _shoot(world, pose)
    assert reading.visible.tolist() == [0]
    assert belief[25, 25, 25] == OCCUPIED
    assert belief[28, 25, 25] == FREE
    assert belief[29, 25, 25] == TARGET


def test_writes_the_true_labels_of_exactly_the_set():
    tree = Tree((0.51, 0.51), 0.06, 0.8)
    targets = [[_v(28), _v(25), _v(25)], [_v(27), _v(20), _v(30)], [_v(10), _v(25), _v(25)]]
    world = _scene(targets, trees=[tree])
    sensor = PyramidSensor(PYRAMID, world)
    belief = BeliefMap(RES).labels
    reading = sensor.observe(Pose(*EYE, 0.0), belief)
    vox = np.asarray(EYE_VOXEL) + sensor.offsets_for(0.0)
    expected = np.zeros_like(belief, dtype=bool)
    expected[vox[:, 0], vox[:, 1], vox[:, 2]] = True
    assert np.array_equal(belief != UNKNOWN, expected)
    assert np.array_equal(belief[expected], world.labels[expected])
    assert {OCCUPIED, FREE, TARGET} <= set(np.unique(belief[expected]).tolist())
    assert sorted(reading.visible.tolist()) == [0, 1]  # the third is behind the robot
    assert reading.visible.dtype == np.int64
    assert reading.pose == Pose(*EYE, 0.0)


def test_several_targets_in_one_voxel_are_all_seen():
    i, j, k = EYE_VOXEL
    centre = np.array([_v(i + 6), _v(j + 1), _v(k - 2)])
    shared = [centre + d for d in ([0, 0, 0], [0.004, -0.003, 0.002], [-0.006, 0.005, 0.0])]
    world = _scene([*shared, [_v(i + 9), _v(j), _v(k)]])
    assert len(world.slot_keys) == 2
    reading, _ = _shoot(world, Pose(*EYE, 0.0))
    assert sorted(reading.visible.tolist()) == [0, 1, 2, 3]
    # every shot reports them again (visible lists all, not only new ones)
    sensor = PyramidSensor(PYRAMID, world)
    belief = BeliefMap(RES).labels
    for _ in range(2):
        assert sorted(sensor.observe(Pose(*EYE, 0.0), belief).visible.tolist()) == [0, 1, 2, 3]


def test_voxels_outside_the_grid_are_skipped():
    corner = (_v(45), _v(45), _v(48))  # 4 voxels from the +x face, 1 from the top
    world = _scene([[_v(49), _v(49), _v(49)]])
    sensor = PyramidSensor(PYRAMID, world)
    belief = BeliefMap(RES).labels
    reading = sensor.observe(Pose(*corner, 0.0), belief)
    assert reading.visible.tolist() == [0]
    vox = np.array([45, 45, 48]) + sensor.offsets_for(0.0)
    inside = np.all((vox >= 0) & (vox < RES), axis=1)
    assert 0 < np.count_nonzero(belief != UNKNOWN) == np.count_nonzero(inside) < 3836
