"""The dynamic graph: the candidate actions rebuilt around the robot at each step.

See docs/design.md, Graph.

``K`` positions are sampled uniformly (by volume) in the annulus
``radius_min <= |p - p_t| <= radius_max``, kept only when they lie in known-free voxels
inside the workspace and the straight segment from ``p_t`` is clear (known free, no known
obstacle within ``margin_voxels``). The current position is position 0. Every position
carries every yaw in ``yaws``: node ``i`` is position ``i // |D|`` with yaw ``i % |D|``,
so the node set has a fixed size ``L = (K + 1) |D|``; positions not found within
``max_sample_tries`` samples are padding (``valid`` false).

Edges are implicit and complete: ``cost(a_i, a_j) = |p_i - p_j| + C_s [yaw_i != yaw_j]``
(:mod:`ipp3d.graph.costs`). An action is legal when it is valid, affordable with the
remaining budget and not the robot's current pose.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, NamedTuple

import numpy as np

from ipp3d.config import Config, require
from ipp3d.graph.costs import action_cost as action_cost
from ipp3d.graph.costs import action_costs
from ipp3d.graph.sampling import AnnulusSampler
from ipp3d.world.pose import Pose, same_yaw, yaw_changed
from ipp3d.world.workspace import Grid

DEFAULT_YAWS = (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)
"""The yaw set D of the paper."""

MAX_NODES = 4096
"""Largest padded node count L = (K + 1) |D|. Every step builds L-row arrays, predicts
the GP at all L nodes, the policy attends over all pairs of nodes and the full edge-cost
matrix has L^2 entries (128 MiB at 4096); the paper uses L = 84."""

GRAPH_KINDS = ("dynamic", "global")
"""Graph kinds: the paper's dynamic graph rebuilt around the robot each step, or a static
roadmap of the whole workspace (:mod:`ipp3d.graph.global_graph`, the CAtNIPP baseline)."""

MAX_SAMPLE_BATCH = 65536
"""Largest vectorised sampling batch: a batch allocates a few ``sample_batch x 3``
arrays (1.5 MiB each at the cap); bigger batches buy no speed."""


@dataclasses.dataclass(frozen=True)
class GraphConfig(Config):
    """Graph construction parameters (the dynamic graph by default, or the global one)."""

    kind: str = "dynamic"
    """``dynamic`` (candidates resampled around the robot every step, in known free space)
    or ``global`` (one roadmap of the whole workspace per mission, obstacles ignored)."""
    k: int = 20
    """Number of sampled candidate positions K; (K + 1) |D| nodes must be at most 4096."""
    radius_min: float = 0.1
    """Inner radius of the sampling annulus, in metres."""
    radius_max: float = 0.3
    """Outer radius C of the sampling annulus (the local region), in metres."""
    yaws: tuple[float, ...] = DEFAULT_YAWS
    """Yaw set D in radians (any finer set works)."""
    yaw_cost: float = 0.05
    """Cost C_s added to an edge that changes yaw (metres of budget)."""
    margin_voxels: int = 1
    """Clearance from known obstacles along a candidate segment, in voxels (``margin``
    gives it in metres instead)."""
    max_sample_tries: int = 400
    """Sample budget per step; fewer found positions leave padded nodes."""
    sample_batch: int = 40
    """Positions drawn per vectorised batch while sampling (at most 65536)."""
    global_positions: int = 200
    """Global graph: positions sampled uniformly in the workspace (the start is added)."""
    global_neighbours: int = 20
    """Global graph: each position is linked to this many nearest positions (k-NN)."""
    view_feature: bool = False
    """Give every node a tenth feature, the fraction of its view volume still unknown
    (:mod:`ipp3d.graph.view`; a next-best-view cue, not in the paper). Policies are
    trained with or without it."""
    margin: float | None = None
    """Clearance in metres; when set, a mission uses ``ceil(margin / voxel_size)`` voxels
    of its world in place of ``margin_voxels`` (null: ``margin_voxels``)."""

    LENGTHS: ClassVar[tuple[str, ...]] = ("radius_min", "radius_max", "yaw_cost", "margin")

    def __post_init__(self) -> None:
        require(self.kind in GRAPH_KINDS, f"kind must be one of {', '.join(GRAPH_KINDS)}")
        require(self.k >= 1, "k must be >= 1")
        require(self.global_positions >= 1, "global_positions must be >= 1")
        require(
            1 <= self.global_neighbours <= self.global_positions,
            "global_neighbours must be in [1, global_positions]",
        )
        require(
            0 <= self.radius_min < self.radius_max,
            "radius_min must satisfy 0 <= radius_min < radius_max",
        )
        require(len(self.yaws) >= 1, "yaws must not be empty")
        require(
            self.n_nodes <= MAX_NODES,
            f"{self._size_field}: ({self._size_field} + 1) * len(yaws) = {self.n_nodes} "
            f"graph nodes, at most {MAX_NODES} allowed",
        )
        require(all(0 <= y < 2 * math.pi for y in self.yaws), "yaws must lie in [0, 2*pi) radians")
        require(
            all(not same_yaw(a, b) for i, a in enumerate(self.yaws) for b in self.yaws[i + 1 :]),
            "yaws must be distinct directions",
        )
        require(self.yaw_cost >= 0, "yaw_cost must be >= 0")
        require(self.margin_voxels >= 0, "margin_voxels must be >= 0")
        require(self.margin is None or self.margin >= 0, "margin must be null or >= 0")
        require(self.max_sample_tries >= self.k, "max_sample_tries must be >= k")
        require(self.sample_batch >= 1, "sample_batch must be >= 1")
        require(
            self.sample_batch <= MAX_SAMPLE_BATCH,
            f"sample_batch must be <= {MAX_SAMPLE_BATCH}, got {self.sample_batch}",
        )

    @property
    def n_positions(self) -> int:
        """Positions of the graph, the current (dynamic) or start (global) one included."""
        return (self.global_positions if self.kind == "global" else self.k) + 1

    @property
    def _size_field(self) -> str:
        return "global_positions" if self.kind == "global" else "k"

    @property
    def n_nodes(self) -> int:
        """Fixed (padded) node count L = (K + 1) |D| (K = global_positions when global)."""
        return self.n_positions * len(self.yaws)


class DynamicGraph(NamedTuple):
    """One step's candidate actions; all arrays have the padded length L."""

    poses: np.ndarray
    """``L x 4`` node actions (x, y, z, yaw); padding rows repeat the current pose."""
    valid: np.ndarray
    """``L`` bool: the node exists (is not padding)."""
    legal: np.ndarray
    """``L`` bool: the action can be taken now (valid, affordable, not staying)."""
    cost: np.ndarray
    """``L`` cost from the current pose to each node."""
    n_positions: int
    """Positions found, the current one included (at most K + 1)."""
    n_yaws: int
    """|D|."""
    current: int = 0
    """Index of the node that is the robot's current pose (the policy's LSTM input)."""

    @property
    def n_valid(self) -> int:
        """Number of real (non-padding) nodes."""
        return self.n_positions * self.n_yaws

    def edge_costs(self, yaw_cost: float) -> np.ndarray:
        """Full ``L x L`` edge cost matrix (padding included; mask it with ``valid``)."""
        return action_costs(self.poses[:, None, :], self.poses[None, :, :], yaw_cost)


class GraphBuilder:
    """Builds dynamic graphs for one mission, reusing its scratch buffers."""

    def __init__(self, config: GraphConfig, resolution: Grid) -> None:
        self.config = config
        self.resolution = resolution
        """The grid: a workspace, or the unit cube of a resolution."""
        self._yaws = np.asarray(config.yaws, dtype=np.float64)
        self.sampler = AnnulusSampler(
            config.radius_min,
            config.radius_max,
            config.margin_voxels,
            tries=config.max_sample_tries,
            batch=config.sample_batch,
            resolution=resolution,
        )
        """The graph's position sampler (search planners simulate graphs with their own)."""

    def set_extra_margin(self, voxels: int) -> None:
        """Keep ``margin_voxels + voxels`` from known obstacles from now on (a drifting
        robot's growing clearance, :class:`~ipp3d.mission.localisation.PoseDrift`)."""
        self.sampler.margin = self.config.margin_voxels + int(voxels)

    def sample_positions(
        self, belief: np.ndarray, position: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """Up to K reachable known-free positions in the annulus (``n x 3``)."""
        return self.sampler.sample(belief, position, self.config.k, rng)

    def build(
        self,
        belief: np.ndarray,
        pose: Pose,
        remaining_budget: float,
        rng: np.random.Generator,
    ) -> DynamicGraph:
        """Sample a new graph around ``pose`` from the current belief."""
        cfg = self.config
        position = np.array((pose.x, pose.y, pose.z))
        sampled = self.sample_positions(belief, position, rng)
        n_pos = 1 + sampled.shape[0]
        n_yaw = self._yaws.shape[0]
        poses = np.empty((cfg.n_nodes, 4))
        poses[:, :3] = position
        poses[:, 3] = pose.yaw
        block = poses[: n_pos * n_yaw].reshape(n_pos, n_yaw, 4)
        block[1:, :, :3] = sampled[:, None, :]
        block[:, :, 3] = self._yaws
        valid = np.zeros(cfg.n_nodes, dtype=np.bool_)
        valid[: n_pos * n_yaw] = True
        cost = action_costs(np.asarray(pose), poses, cfg.yaw_cost)
        staying = np.all(poses[:, :3] == position, axis=1) & ~yaw_changed(pose.yaw, poses[:, 3])
        legal = valid & ~staying & (cost <= remaining_budget)
        current = int(np.argmin(cost[:n_yaw]))
        return DynamicGraph(poses, valid, legal, cost, n_pos, n_yaw, current)
