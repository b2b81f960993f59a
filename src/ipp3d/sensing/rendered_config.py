"""Configuration of the rendered camera and of its perception noise.

:class:`RenderedConfig` holds the image size and the detector; the field of view and the
range are the sensor's own (:class:`~ipp3d.sensing.camera.SensorConfig`). Every noise
field of :class:`PerceptionNoiseConfig` is off (0) by default; lengths are metres, as
measured in the world through the scenario's ``metric_scale``
(:func:`~ipp3d.world.metric.metres_per_unit`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from ipp3d.belief.logodds import LogOddsConfig
from ipp3d.config import Config, require
from ipp3d.world.meshes import MeshConfig

MAX_IMAGE_SIDE = 1024
"""Largest image width or height in pixels."""
RAY_ENGINES = ("auto", "packets", "embreex")
"""The ray engines of :class:`RenderedConfig`."""


@dataclasses.dataclass(frozen=True)
class RenderedConfig(Config):
    """Image, detector and mapping of the ``rendered`` sensor model."""

    width: int = 128
    """Image width in pixels (across the horizontal field of view)."""
    height: int = 128
    """Image height in pixels (across the vertical field of view)."""
    min_pixels: int = 4
    """An apple is detected when at least this many of its pixels are visible within
    range, as a segmentation network needs a few pixels of a fruit to report it."""
    match_radius_m: float = 1.0
    """A detection finds the nearest true apple within this distance (metres, measured
    where the detection was placed in the world); one that matches none is a false
    detection."""
    mesh: MeshConfig = dataclasses.field(default_factory=MeshConfig)
    """How the scenario's solids become the surfaces the camera renders."""
    logodds: LogOddsConfig = dataclasses.field(default_factory=LogOddsConfig)
    """The log-odds update turning depth images into the occupancy belief."""
    engine: str = "auto"
    """Ray engine (:mod:`ipp3d.sensing.embree`): ``auto`` traces 16-ray Embree packets
    where the installed Embree allows it and falls back to embreex; ``packets`` requires
    the packets; ``embreex`` always uses embreex's one-ray calls. All give the same image."""

    def __post_init__(self) -> None:
        require(self.engine in RAY_ENGINES, f"engine must be one of {', '.join(RAY_ENGINES)}")
        require(1 <= self.width <= MAX_IMAGE_SIDE, f"width must be in [1, {MAX_IMAGE_SIDE}]")
        require(1 <= self.height <= MAX_IMAGE_SIDE, f"height must be in [1, {MAX_IMAGE_SIDE}]")
        require(self.min_pixels >= 1, "min_pixels must be >= 1")
        require(self.match_radius_m > 0, "match_radius_m must be > 0")


@dataclasses.dataclass(frozen=True)
class PerceptionNoiseConfig(Config):
    """What a real depth camera and fruit detector get wrong (all off by default).

    Only the ``rendered`` sensor model renders images, so only it takes these; any
    non-zero field with another model is a ConfigError.
    """

    depth_sigma0_m: float = 0.0
    """Depth noise at zero range (metres): the standard deviation of a pixel's range is
    ``depth_sigma0_m + depth_k_per_m * d**2`` at range ``d`` metres, as for stereo and
    structured-light cameras whose error grows with the square of the distance."""
    depth_k_per_m: float = 0.0
    """Growth of the depth noise with the squared range (1/metre, see above): 0.001
    adds 0.9 cm at 3 m and 10 cm at 10 m."""
    miss_base: float = 0.0
    """Probability of missing a fully visible apple right in front of the camera."""
    miss_per_m: float = 0.0
    """Added miss probability per metre of range to the apple (small fruit far away)."""
    miss_occluded: float = 0.0
    """Added miss probability of an apple fully hidden but for ``min_pixels`` pixels;
    scaled by the occluded fraction (1 - visible pixels / pixels it would cover unhidden).
    The miss probability is ``miss_base + miss_per_m * d + miss_occluded * occluded``,
    clipped to [0, 1]."""
    false_per_image: float = 0.0
    """Mean number of false detections per image (Poisson): fruit-like leaves, each
    reported at the 3D point of a random pixel with a depth return."""
    position_sigma_m: float = 0.0
    """Standard deviation (metres, per world axis) of a detection's position around the
    centroid of its pixels' 3D points."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            require(getattr(self, f.name) >= 0, f"{f.name} must be >= 0")
        require(self.false_per_image <= 1000, "false_per_image must be <= 1000")

    @property
    def enabled(self) -> bool:
        """Whether any noise is on."""
        return any(getattr(self, f.name) > 0 for f in dataclasses.fields(self))


NOISE_LEVELS: dict[str, dict[str, Any]] = {
    "none": {},
    "moderate": {
        "depth_sigma0_m": 0.01,
        "depth_k_per_m": 0.001,
        "miss_base": 0.05,
        "miss_per_m": 0.01,
        "miss_occluded": 0.3,
        "false_per_image": 0.2,
        "position_sigma_m": 0.1,
    },
    "strong": {
        "depth_sigma0_m": 0.02,
        "depth_k_per_m": 0.003,
        "miss_base": 0.1,
        "miss_per_m": 0.02,
        "miss_occluded": 0.6,
        "false_per_image": 1.0,
        "position_sigma_m": 0.3,
    },
}
"""The perception noise of the measured levels (fields of :class:`PerceptionNoiseConfig`)."""
