"""World: scenarios, generated orchards (by family name) and the true voxel grid."""

from ipp3d.world.families import (
    WorldFamily,
    available_families,
    make_scenario,
    register_family,
    world_family,
)
from ipp3d.world.generate import OrchardConfig, grid_orchard, random_orchard
from ipp3d.world.pose import Pose
from ipp3d.world.realistic import RealisticOrchardConfig, realistic_orchard
from ipp3d.world.scenario import Scenario
from ipp3d.world.solids import Crown, Obstacle, Tree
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
    "WorldFamily",
    "available_families",
    "grid_orchard",
    "make_scenario",
    "random_orchard",
    "realistic_orchard",
    "register_family",
    "world_family",
]
