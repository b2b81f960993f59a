"""Belief: the occupancy map, the utility Gaussian process and its simulated futures."""

from ipp3d.belief.fantasy import FantasyGP, information_gain
from ipp3d.belief.gp import GPConfig, IncrementalGP, embed_actions
from ipp3d.belief.occupancy import BeliefMap

__all__ = [
    "BeliefMap",
    "FantasyGP",
    "GPConfig",
    "IncrementalGP",
    "embed_actions",
    "information_gain",
]
