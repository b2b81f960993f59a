"""Graph: the dynamic and the global graph of candidate actions, costs, sampling, reachability."""

from ipp3d.graph.builders import make_graph_builder
from ipp3d.graph.costs import BUDGET_EPS, action_cost, action_costs
from ipp3d.graph.dynamic_graph import DEFAULT_YAWS, DynamicGraph, GraphBuilder, GraphConfig
from ipp3d.graph.global_graph import GlobalGraphBuilder

__all__ = [
    "BUDGET_EPS",
    "DEFAULT_YAWS",
    "DynamicGraph",
    "GlobalGraphBuilder",
    "GraphBuilder",
    "GraphConfig",
    "action_cost",
    "action_costs",
    "make_graph_builder",
]
