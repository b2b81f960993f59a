"""ipp3d: adaptive informative path planning over dynamic graphs in unknown 3D worlds."""

__version__ = "0.1.0"
