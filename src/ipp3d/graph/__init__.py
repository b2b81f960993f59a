"""Graph: the dynamic graph of candidate actions."""

from ipp3d.graph.dynamic_graph import (
    DEFAULT_YAWS,
    DynamicGraph,
    GraphBuilder,
    GraphConfig,
    action_cost,
)

__all__ = ["DEFAULT_YAWS", "DynamicGraph", "GraphBuilder", "GraphConfig", "action_cost"]
