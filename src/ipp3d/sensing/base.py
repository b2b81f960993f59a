"""What every sensor model provides: one shot from a pose updates the belief and reports
the targets seen.

A mission talks to its sensor only through :class:`Sensor`, so any object with a
matching ``observe`` method can be injected (a custom model, a test double); the shipped
models are looked up by name in :mod:`ipp3d.sensing.models`.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from ipp3d.world.pose import Pose


class Reading(NamedTuple):
    """What one sensor shot saw."""

    pose: Pose
    """Where the shot was taken."""
    visible: np.ndarray
    """Ids of all targets seen in this shot (int64, each once), new or not."""


@runtime_checkable
class Sensor(Protocol):
    """A sensor bound to a true world.

    ``observe`` writes the true label of every voxel the shot observes into ``belief``
    (the ``R x R x R`` uint8 belief grid, updated in place) and returns the targets seen.
    It must never read ``belief`` to decide what is visible: the truth comes from the
    sensor's own world.
    """

    def observe(self, pose: Pose, belief: np.ndarray) -> Reading:
        """Take one shot from ``pose``: update ``belief`` in place, return what was seen."""
        ...
