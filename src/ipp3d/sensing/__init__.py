"""Sensing: the ray-cast camera."""

from ipp3d.sensing.camera import Camera, Observation, SensorConfig

__all__ = ["Camera", "Observation", "SensorConfig"]
