"""Sensors: the town raster, the UAV's downward camera, the UGV's forward camera and the
bird's-eye overview. All images are RGB uint8.

A frame is the lit static layer (:class:`TownRaster`, per :class:`Lighting`), the
objects drawn over it by the painter, then the camera's image-space ``effects``; see
``docs/rendering.md``.
"""

from agc_env.sensors.downward import DownwardCamera
from agc_env.sensors.effects import Effect, FrameContext, SensorNoise
from agc_env.sensors.forward import ForwardCamera
from agc_env.sensors.lighting import Lighting
from agc_env.sensors.overview import compose_frame, render_overview
from agc_env.sensors.raster import TownRaster

__all__ = [
    "DownwardCamera",
    "Effect",
    "ForwardCamera",
    "FrameContext",
    "Lighting",
    "SensorNoise",
    "TownRaster",
    "compose_frame",
    "render_overview",
]
