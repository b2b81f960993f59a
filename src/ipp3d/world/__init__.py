"""World: scenarios, generated orchards and the true voxel grid."""

from ipp3d.world.generate import OrchardConfig, grid_orchard, random_orchard
from ipp3d.world.pose import Pose
from ipp3d.world.realistic import RealisticOrchardConfig, realistic_orchard
from ipp3d.world.scenario import Crown, Obstacle, Scenario, Tree
from ipp3d.world.world import World

__all__ = [
    "Crown",
    "Obstacle",
    "OrchardConfig",
    "Pose",
    "RealisticOrchardConfig",
    "Scenario",
    "Tree",
    "World",
    "grid_orchard",
    "random_orchard",
    "realistic_orchard",
]
