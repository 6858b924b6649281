"""The sun and sky light of a frame: cast-shadow geometry and Lambert shading.

A :class:`Lighting` is the per-episode light both cameras share. It moves and darkens
every cast shadow (the static ones of the ground layer, see
:meth:`agc_env.sensors.raster.TownRaster.with_lighting`, and the vehicles' drawn per frame) and
shades every wall, body panel and tree crown. ``Lighting()`` is the first release's fixed
look; image-space effects (exposure, white balance, haze, noise) are not light, they are
post-processing (:mod:`agc_env.sensors.effects`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Lighting:
    """Sun direction and the two light terms of the shading model.

    Attributes:
        sun_azimuth_deg: direction towards the sun, degrees counter-clockwise from +x
            (east); the default -62 puts the sun in the south-south-east.
        sun_elevation_deg: the sun's height above the horizon in degrees; at or below 0
            nothing casts a shadow and only ambient light shades.
        ambient: light every surface receives.
        diffuse: sunlight, times the cosine between a surface's normal and the sun.
        shadow_darken: fraction of a sunlit ground's brightness a cast shadow removes.
            :meth:`from_sun` derives it from the two light terms.
    """

    sun_azimuth_deg: float = -62.0
    sun_elevation_deg: float = 56.0
    ambient: float = 0.52
    diffuse: float = 0.48
    shadow_darken: float = 0.42

    def __post_init__(self):
        for name in ("sun_azimuth_deg", "sun_elevation_deg", "ambient", "diffuse"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"Lighting.{name} must be finite, got {getattr(self, name)}")
        if self.ambient < 0 or self.diffuse < 0 or self.ambient + self.diffuse <= 0:
            raise ValueError(f"Lighting needs ambient, diffuse >= 0 and some light: {self}")
        if not 0.0 <= self.shadow_darken <= 1.0:
            raise ValueError(f"Lighting.shadow_darken must be in [0, 1], got {self.shadow_darken}")

    @classmethod
    def from_sun(
        cls, azimuth_deg: float, elevation_deg: float, ambient: float, diffuse: float
    ) -> Lighting:
        """A lighting whose shadow darkness follows from the model: a shadow keeps only
        the ambient part of the light a sunlit ground receives."""
        up = ambient + diffuse * max(0.0, math.sin(math.radians(elevation_deg)))
        darken = 1.0 - ambient / up if up > 0 else 0.0
        return cls(azimuth_deg, elevation_deg, ambient, diffuse, darken)

    @property
    def casts_shadows(self) -> bool:
        return self.sun_elevation_deg > 0.0 and self.shadow_darken > 0.0

    @functools.cached_property
    def sun(self) -> np.ndarray:
        """Unit vector (3,) towards the sun, world frame."""
        az, el = math.radians(self.sun_azimuth_deg), math.radians(self.sun_elevation_deg)
        return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])

    @functools.cached_property
    def _up_light(self) -> float:
        return self.ambient + self.diffuse * max(0.0, float(self.sun[2]))

    def shadow_offset(self, height: float) -> np.ndarray:
        """Ground offset (x, y) in metres of the shadow of a point ``height`` m up (zero
        when the sun is down)."""
        if not self.casts_shadows:
            return np.zeros(2)
        az, el = math.radians(self.sun_azimuth_deg), math.radians(self.sun_elevation_deg)
        away = -np.array([math.cos(az), math.sin(az)])
        # a sun within a degree of the horizon casts shadows of at most 57 heights
        return away * (height / math.tan(max(el, math.radians(1.0))))

    def lit(self, color, normals) -> np.ndarray:
        """Colours (N, 3) uint8 of surfaces with ``normals`` (N, 3), normalised so that a
        flat, upward-facing surface shows exactly ``color`` (roofs and paint read true)."""
        n = np.atleast_2d(np.asarray(normals, float))
        lam = self.ambient + self.diffuse * np.clip(n @ self.sun, 0.0, 1.0)
        col = np.broadcast_to(np.asarray(color, float).reshape(-1, 3), (len(n), 3))
        return np.clip(np.rint(col * (lam / self._up_light)[:, None]), 0, 255).astype(np.uint8)


DEFAULT = Lighting()
"""The fixed look of the first release (``appearance="fixed"``)."""
