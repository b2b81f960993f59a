"""The observation schedule (``ipp3d.mission.schedule``): invariants of a leg's photos."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from ipp3d.mission.schedule import SHOT_EPS, leg_offsets, leg_photos

INTERVAL = 0.2

residuals = st.floats(0.0, INTERVAL * (1 - 1e-6))
lengths = st.floats(0.0, 1.0)


@given(residuals, lengths, st.booleans())
def test_photos_fall_every_interval_along_the_leg(
    residual: float, length: float, arrival: bool
) -> None:
    offsets, carried = leg_offsets(residual, length, INTERVAL, arrival)
    assert all(0.0 <= s <= length + 1e-12 for s in offsets)
    assert np.all(np.diff(offsets) >= -1e-12)
    assert np.allclose(np.diff(offsets), INTERVAL)
    assert 0.0 <= carried < INTERVAL + 1e-12
    if length == 0:
        assert offsets == []
        assert carried == residual


@given(residuals, lengths)
def test_travel_is_conserved_without_the_arrival_shot(residual: float, length: float) -> None:
    """Residual in + length = photos x interval + residual out (the paper's schedule)."""
    offsets, carried = leg_offsets(residual, length, INTERVAL, arrival=False)
    if length > 0:
        assert math.isclose(residual + length, len(offsets) * INTERVAL + carried, abs_tol=1e-9)
        expected = math.floor((residual + length) / INTERVAL + SHOT_EPS)
        assert len(offsets) == expected


@given(residuals, st.lists(st.floats(0.0, 0.4), min_size=1, max_size=6), st.booleans())
def test_leg_photos_lie_on_their_legs(residual: float, steps: list[float], arrival: bool) -> None:
    start = np.array([0.5, 0.5, 0.5])
    directions = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.6, 0.8]])
    targets = np.array([(*(start + s * directions[i % 3]), 0.1 * i) for i, s in enumerate(steps)])
    photos = leg_photos(start, residual, targets, INTERVAL, arrival)
    assert photos.poses.shape == (photos.leg.shape[0], 4)
    for pose, leg in zip(photos.poses, photos.leg, strict=True):
        target = targets[leg]
        along = pose[:3] - start
        full = target[:3] - start
        # on the segment start -> target, looking along the target's yaw
        assert np.allclose(np.cross(along, full), 0.0, atol=1e-9)
        assert np.dot(along, full) >= -1e-12
        assert np.linalg.norm(along) <= np.linalg.norm(full) + 1e-9
        assert pose[3] == target[3]
    if arrival:  # every leg photographs at least its arrival
        assert set(photos.leg.tolist()) == set(range(len(steps)))
