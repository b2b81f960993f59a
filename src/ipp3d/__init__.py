"""ipp3d: adaptive informative path planning over dynamic graphs in unknown 3D worlds."""

from ipp3d import _jit_cache

__version__ = "0.1.0"

_jit_cache.configure()
