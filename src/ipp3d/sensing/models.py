"""The registry of shipped sensor models, looked up by :attr:`SensorConfig.model`."""

from __future__ import annotations

from collections.abc import Callable

from ipp3d.errors import ConfigError
from ipp3d.sensing.base import Sensor
from ipp3d.sensing.camera import Camera, SensorConfig
from ipp3d.sensing.pyramid import PyramidSensor
from ipp3d.world.world import World

SensorFactory = Callable[[SensorConfig, World], Sensor]
"""Builds a sensor bound to a true world from its configuration."""

SENSOR_MODELS: dict[str, SensorFactory] = {
    "camera": Camera,
    "pyramid": PyramidSensor,
}
"""Sensor classes by model name (the values of :data:`~ipp3d.sensing.camera.SensorModel`)."""


def make_sensor(config: SensorConfig, world: World) -> Sensor:
    """The sensor ``config.model`` names, bound to ``world``."""
    factory = SENSOR_MODELS.get(config.model)
    if factory is None:
        raise ConfigError(
            f"sensor.model must be one of {sorted(SENSOR_MODELS)}, got {config.model!r}"
        )
    return factory(config, world)
