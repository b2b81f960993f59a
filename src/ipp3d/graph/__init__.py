"""Graph: the dynamic graph of candidate actions, its costs, sampling and reachability."""

from ipp3d.graph.costs import BUDGET_EPS, action_cost, action_costs
from ipp3d.graph.dynamic_graph import DEFAULT_YAWS, DynamicGraph, GraphBuilder, GraphConfig

__all__ = [
    "BUDGET_EPS",
    "DEFAULT_YAWS",
    "DynamicGraph",
    "GraphBuilder",
    "GraphConfig",
    "action_cost",
    "action_costs",
]
