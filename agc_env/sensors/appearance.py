"""The look of an episode: the appearance draw and what it does to both cameras.

:func:`draw` turns an :class:`~agc_env.config.AppearanceConfig` and the episode's
``stream(seed, "appearance")`` into :class:`Conditions`: sun, exposure, white balance,
cloud, fog, rain, dusk and the sensor's effects, every one a number. ``Conditions``
then sets up the cameras (:meth:`Conditions.apply`): the :class:`Lighting` of both
(shadows, shading), the hood camera's haze and sky, and each camera's image-space
effects (:mod:`agc_env.sensors.grading`, :mod:`agc_env.sensors.weather`,
:mod:`agc_env.sensors.lens`). The neutral conditions (``appearance="fixed"``) are
``Lighting()`` and no effects: the first release's frames, bit for bit.

The ``varied`` distribution, as a city camera sees a year of daytime (the numbers are
in ``docs/env.md``): the weather is clear, overcast, foggy or rainy with the
probabilities of :data:`WEATHER`; independently, one episode in :data:`DUSK_P` is at
dusk (a sun 2-12 degrees up, warm light); the rest of the factors are drawn per weather.
All numbers are drawn in one fixed order whatever is overridden, so setting one factor
never changes the draw of another.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from agc_env.config import AppearanceConfig
from agc_env.sensors import palette
from agc_env.sensors.grading import NEUTRAL_K, ColorGrade
from agc_env.sensors.lens import Jpeg, MotionBlur, ShotNoise, Vignetting
from agc_env.sensors.lighting import DEFAULT, Lighting
from agc_env.sensors.weather import CloudShadows, Haze, RainDrops, WetGround

WEATHER = {"clear": 0.62, "overcast": 0.2, "fog": 0.06, "rain": 0.12}
"""Probabilities of the weather of a ``varied`` episode."""
DUSK_P = 0.1
"""Probability that a ``varied`` episode is at dusk (or dawn)."""

STRENGTH: dict[str, Any] = {
    "sun_azimuth_deg": 150.0,
    "sun_elevation_deg": 22.0,
    "exposure": -0.8,
    "color_temperature": 4300.0,
    "overcast": 0.5,
    "fog": 0.35,
    "rain": 0.8,
    "dusk": 0.8,
    "shot_noise": 5.0,
    "motion_blur": 25.0,
    "vignetting": 0.45,
    "jpeg_quality": 35,
    "paint": True,
}
"""Each factor "on" at a typical strength, the others neutral: what ``agc-vln ablate
appearance`` and the tests switch on one at a time (sun: a low sun from the north-west,
long shadows the other way)."""

FACTOR_GROUPS: dict[str, tuple[str, ...]] = {
    "sun": ("sun_azimuth_deg", "sun_elevation_deg"),
    "exposure": ("exposure",),
    "white_balance": ("color_temperature",),
    "overcast": ("overcast",),
    "fog": ("fog",),
    "rain": ("rain",),
    "dusk": ("dusk",),
    "shot_noise": ("shot_noise",),
    "motion_blur": ("motion_blur",),
    "vignetting": ("vignetting",),
    "jpeg": ("jpeg_quality",),
    "paint": ("paint",),
}
"""The factors by the name a sweep uses, with the config fields each sets."""

AMBIENT, DIFFUSE = DEFAULT.ambient, DEFAULT.diffuse
OVERCAST_SKY = (166, 172, 178)
DUSK_SKY = ((52, 66, 118), (236, 158, 98))


@dataclass(frozen=True)
class Conditions:
    """One episode's appearance, every factor a value (see
    :class:`~agc_env.config.AppearanceConfig` for their meaning); ``weather`` is the
    drawn weather's name and ``seed`` keys the textures (clouds, puddles, drops, noise,
    paint)."""

    sun_azimuth_deg: float = DEFAULT.sun_azimuth_deg
    sun_elevation_deg: float = DEFAULT.sun_elevation_deg
    exposure: float = 0.0
    color_temperature: float = NEUTRAL_K
    overcast: float = 0.0
    fog: float = 0.0
    rain: float = 0.0
    dusk: float = 0.0
    shot_noise: float = 0.0
    motion_blur: float = 0.0
    vignetting: float = 0.0
    jpeg_quality: int = 0
    paint: bool = False
    weather: str = "clear"
    wind_deg: float = 20.0
    wind_speed: float = 5.0
    seed: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Plain values, for infos and records."""
        return dataclasses.asdict(self)

    # -- light -------------------------------------------------------------------------------

    @property
    def lighting(self) -> Lighting:
        """Both cameras' light: the sun's direction; cloud takes the sun's share."""
        if (
            self.sun_azimuth_deg == DEFAULT.sun_azimuth_deg
            and self.sun_elevation_deg == DEFAULT.sun_elevation_deg
            and self.overcast == 0
        ):
            return DEFAULT
        diffuse = DIFFUSE * (1.0 - 0.85 * self.overcast)
        # quantised: equal draws share a lit raster, and the key stays short
        return Lighting.from_sun(
            round(self.sun_azimuth_deg, 1),
            round(self.sun_elevation_deg, 1),
            AMBIENT,
            round(diffuse, 3),
        )

    @property
    def sky(self) -> tuple[tuple, tuple]:
        """The hood camera's sky colours (zenith, horizon)."""
        top, hor = palette.SKY_TOP, palette.SKY_HORIZON
        grey = min(1.0, self.overcast + 0.5 * self.rain)
        top, hor = palette.mix(top, OVERCAST_SKY, grey), palette.mix(hor, OVERCAST_SKY, grey)
        if self.dusk > 0:
            top = palette.mix(top, DUSK_SKY[0], 0.8 * self.dusk)
            hor = palette.mix(hor, DUSK_SKY[1], 0.8 * self.dusk)
        fog = min(1.0, 2.5 * self.fog)
        return palette.mix(top, palette.HAZE, fog), palette.mix(hor, palette.HAZE, fog)

    # -- effects -----------------------------------------------------------------------------

    def effects(self, camera: str, mount_up: float = 1.3) -> list:
        """The image-space effects of ``camera`` (``"downward"`` or ``"forward"``) in
        order: scene (clouds, wet ground), light and haze (one colour table), lens
        (drops, blur, vignetting), sensor (noise, JPEG)."""
        out: list = []
        clear_darken = Lighting.from_sun(
            0.0, max(self.sun_elevation_deg, 0.0), AMBIENT, DIFFUSE
        ).shadow_darken
        if 0.0 < self.overcast < 0.95 and self.sun_elevation_deg > 0:
            wind = math.radians(self.wind_deg)
            out.append(
                CloudShadows(
                    cover=round(self.overcast, 3),
                    darken=round(clear_darken * (1.0 - 0.6 * self.overcast), 3),
                    seed=self.seed,
                    wind=(self.wind_speed * math.cos(wind), self.wind_speed * math.sin(wind)),
                )
            )
        if self.rain > 0:
            out.append(WetGround(round(self.rain, 3), self.seed, self.sky[1]))
        grade = ColorGrade(
            exposure=self.exposure,
            kelvin=self.color_temperature,
            dusk=self.dusk,
            wet=self.rain,
            flat=min(1.0, self.overcast + 0.5 * self.rain),
            fog=self.fog,
        )
        if grade != ColorGrade():
            out.append(grade)
        if self.rain > 0 and camera == "forward":
            out.append(RainDrops(int(round(8 + 40 * self.rain)), self.seed + 2))
        if self.motion_blur > 0:
            out.append(MotionBlur(self.motion_blur, mount_up))
        if self.vignetting > 0:
            out.append(Vignetting(self.vignetting))
        if self.shot_noise > 0:
            out.append(ShotNoise(self.shot_noise))
        if self.jpeg_quality > 0:
            out.append(Jpeg(self.jpeg_quality))
        return out

    def apply(self, camera, base_effects=()) -> None:
        """Set up ``camera`` (a downward or forward camera) for these conditions: its
        lighting, its effects (``base_effects`` first: the config's ``noise_std``) and,
        for the hood camera, haze and sky."""
        camera.lighting = self.lighting
        extra = self.effects(camera.kind, getattr(camera, "mount_up", 1.3))
        camera.effects = tuple(base_effects) + tuple(extra)
        camera.forget()
        if camera.kind != "forward":
            return
        if self.fog > 0 or self.overcast > 0 or self.rain > 0 or self.dusk > 0:
            camera.set_weather(Haze(round(self.fog, 3)), self.sky)
        else:
            camera.set_weather()

    @property
    def random_effects(self) -> bool:
        """Whether an effect draws per frame (needs the frame generator)."""
        return self.shot_noise > 0


NEUTRAL = Conditions()
"""The first release's look (``appearance="fixed"``)."""


def _varied(rng: np.random.Generator) -> dict[str, Any]:
    """One draw of every factor from the ``varied`` distribution (fixed order)."""
    # every factor's uniforms, drawn at once (overrides change none), as Python floats:
    # the conditions go into infos and records, which hold plain types
    u = rng.random(24).tolist()
    names = list(WEATHER)
    weather = names[int(np.searchsorted(np.cumsum(list(WEATHER.values())), u[0] * 0.999999))]
    dusk = 0.4 + 0.6 * u[2] if u[1] < DUSK_P else 0.0
    elevation = 2.0 + 10.0 * (1.0 - dusk) * u[3] if dusk else 15.0 + 55.0 * u[3]
    overcast = {
        "clear": 0.35 * u[5] ** 2,
        "overcast": 0.6 + 0.4 * u[5],
        "fog": 0.5 + 0.5 * u[5],
        "rain": 0.75 + 0.25 * u[5],
    }[weather]
    fog = {
        "clear": 0.04 * u[6],
        "overcast": 0.1 * u[6],
        "fog": 0.2 + 0.4 * u[6],
        "rain": 0.05 + 0.15 * u[6],
    }[weather]
    rain = 0.3 + 0.7 * u[7] if weather == "rain" else 0.0
    exposure = float(np.clip(0.3 * _normal(u[8], u[9]), -0.8, 0.8))
    kelvin = 6500.0 + 500.0 * _normal(u[10], u[11]) + (400.0 if overcast > 0.5 else 0.0)
    dim = max(overcast, dusk)
    return {
        "sun_azimuth_deg": 360.0 * u[4],
        "sun_elevation_deg": elevation,
        "exposure": exposure,
        "color_temperature": float(np.clip(kelvin, 5000.0, 8500.0)),
        "overcast": overcast,
        "fog": fog,
        "rain": rain,
        "dusk": dusk,
        "shot_noise": (1.0 + 2.0 * u[12]) * (1.0 + 1.5 * dusk),
        "motion_blur": 2.0 + 4.0 * u[13] + 10.0 * dim + 12.0 * dusk,
        "vignetting": 0.05 + 0.25 * u[14],
        "jpeg_quality": int(70 + 26 * u[15]),
        "paint": True,
        "wind_deg": 360.0 * u[16],
        "wind_speed": 2.0 + 8.0 * u[17],
        "seed": int(u[18] * 2**31),
    }


def _normal(a: float, b: float) -> float:
    """A standard normal from two uniforms (Box-Muller)."""
    return math.sqrt(-2.0 * math.log(max(a, 1e-12))) * math.cos(2 * math.pi * b)


def draw(config: AppearanceConfig, rng: np.random.Generator) -> Conditions:
    """The conditions of one episode: the distribution's draw (``fixed``: neutral), then
    the factors ``config`` sets."""
    values = _varied(rng) if config.distribution == "varied" else {}
    set_ = config.overrides()
    if "jpeg_quality" in set_:
        set_["jpeg_quality"] = int(set_["jpeg_quality"])
    if "dusk" in set_ and "sun_elevation_deg" not in set_ and set_["dusk"] > 0:
        # dusk without a sun elevation: the sun low, as dusk has it
        set_["sun_elevation_deg"] = 2.0 + 10.0 * (1.0 - set_["dusk"])
    out = {**values, **set_}
    out["weather"] = _weather_name(out)
    return dataclasses.replace(NEUTRAL, **out)


def _weather_name(values: dict[str, Any]) -> str:
    """The weather's name from its factors (what a record and a report show)."""
    if values.get("rain", 0) > 0:
        return "rain"
    if values.get("fog", 0) >= 0.2:
        return "fog"
    return "overcast" if values.get("overcast", 0) >= 0.6 else "clear"
