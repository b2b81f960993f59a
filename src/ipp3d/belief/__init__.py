"""Belief: the occupancy map and the utility Gaussian process."""

from ipp3d.belief.gp import GPConfig, IncrementalGP, embed_actions
from ipp3d.belief.occupancy import BeliefMap

__all__ = ["BeliefMap", "GPConfig", "IncrementalGP", "embed_actions"]
