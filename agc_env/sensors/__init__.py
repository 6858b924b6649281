"""Sensors: the static town raster, the UAV's downward camera, the UGV's forward camera
and the bird's-eye overview. All images are RGB uint8."""

from agc_env.sensors.downward import DownwardCamera
from agc_env.sensors.forward import ForwardCamera
from agc_env.sensors.overview import compose_frame, render_overview
from agc_env.sensors.raster import TownRaster

__all__ = ["DownwardCamera", "ForwardCamera", "TownRaster", "compose_frame", "render_overview"]
