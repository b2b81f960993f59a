"""Sensing: the sensor protocol, the ray-cast camera and the see-through voxel pyramid."""

from ipp3d.sensing.base import Reading, Sensor
from ipp3d.sensing.camera import Camera, SensorConfig, SensorModel
from ipp3d.sensing.models import SENSOR_MODELS, make_sensor
from ipp3d.sensing.pyramid import PyramidSensor

__all__ = [
    "SENSOR_MODELS",
    "Camera",
    "PyramidSensor",
    "Reading",
    "Sensor",
    "SensorConfig",
    "SensorModel",
    "make_sensor",
]
