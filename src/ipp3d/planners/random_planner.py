"""Uniformly random choice among the legal actions of the dynamic graph."""

from __future__ import annotations

import numpy as np

from ipp3d.mission.mission import Mission
from ipp3d.planners.base import Decision, Planner, register


@register
class RandomPlanner(Planner):
    """Picks a legal node uniformly at random from its own generator."""

    name = "random"

    def plan(self, mission: Mission) -> Decision:
        legal = np.flatnonzero(mission.graph.legal)
        return int(legal[self.rng.integers(legal.shape[0])])
