"""What the policy sees at one step, built from a mission (numpy, no torch).

The base node features come from :func:`ipp3d.graph.features.node_features`. The network
adds derived per-node features itself (see :func:`ipp3d.policy.network.augment_features`)
so that the gym observation stays unchanged.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ipp3d.graph.dynamic_graph import DynamicGraph
from ipp3d.graph.features import node_features
from ipp3d.mission.mission import Mission


class Observation(NamedTuple):
    """One step's policy input for a single graph (arrays of the padded length L)."""

    nodes: np.ndarray
    """``L x F`` float32 node features."""
    valid: np.ndarray
    """``L`` bool: real (non-padding) nodes."""
    legal: np.ndarray
    """``L`` bool: actions that may be taken now."""
    current: int
    """Index of the node equal to the robot's current pose (the LSTM input)."""
    mu_th: float
    """UCB threshold of the high-interest set (part of the planning state)."""


def current_node(graph: DynamicGraph) -> int:
    """The node that is the robot's current pose: position 0 with zero cost."""
    n = graph.n_yaws
    return int(np.argmin(graph.cost[:n]))


def observe(mission: Mission) -> Observation:
    """The policy input of ``mission``'s current dynamic graph."""
    g = mission.graph
    nodes = node_features(
        g, mission.graph_mean, mission.graph_var, mission.remaining_budget, mission.budget
    )
    return Observation(
        nodes, g.valid.copy(), g.legal.copy(), current_node(g), mission.config.reward.mu_th
    )
