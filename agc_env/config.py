"""The environment's configuration: one frozen dataclass with validated values.

Every value has the original protocol's default (DESIGN section 1). ``EnvConfig()`` is the
default config; ``EnvConfig.from_dict({"uav_camera.rate_hz": 2})`` or
``config.replace(**{"termination": "either"})`` change it, with dotted keys for the
nested camera and traffic configs (``"traffic.cars": 30``). A bad value raises
:class:`ConfigError` naming the field; ``nan`` and ``inf`` are rejected in every numeric
field (:func:`check_finite`).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the field."""


def _check(cond: bool, name: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"{name}: {msg}")


def check_finite(obj: Any) -> None:
    """Reject ``nan`` and ``inf`` in every numeric field of dataclass ``obj``.

    Walks nested dataclasses, tuples and lists, so a config section added later is
    covered without code of its own; the error names the dotted field
    (``uav_camera.rate_hz``). Run first in ``__post_init__``: a NaN passes no range check
    in a readable way, and an infinite budget, speed or reward passes most of them.
    """
    for name, value in _numbers(obj, ""):
        if not math.isfinite(value):
            raise ConfigError(f"{name}: must be a finite number, got {value!r}")


def _numbers(value: Any, name: str):
    """(dotted name, value) of every real number in ``value``, recursively."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            yield from _numbers(getattr(value, f.name), f"{name}.{f.name}" if name else f.name)
    elif isinstance(value, Mapping):
        for key, item in value.items():
            yield from _numbers(item, f"{name}.{key}" if name else str(key))
    elif isinstance(value, (tuple, list)):
        for i, item in enumerate(value):
            yield from _numbers(item, f"{name}[{i}]")
    elif isinstance(value, numbers.Real) and not isinstance(value, bool):
        yield name, float(value)


@dataclass(frozen=True)
class DownwardCameraConfig:
    """The UAV's downward RGB camera (pinhole, square pixels, principal point at centre).

    ``rate_hz`` is the capture rate in simulated time; between captures the last frame
    is returned with its capture time. ``rate_hz=0`` or ``enabled=False`` turns the
    camera off (black frames stamped -1), for methods that never look.
    """

    width: int = 1280
    height: int = 960
    fov_deg: float = 108.0
    rate_hz: float = 1.0
    enabled: bool = True
    noise_std: float = 0.0

    def __post_init__(self):
        check_finite(self)
        _check(16 <= self.width <= 8192, "width", f"must be in [16, 8192], got {self.width}")
        _check(16 <= self.height <= 8192, "height", f"must be in [16, 8192], got {self.height}")
        _check(
            10.0 <= self.fov_deg <= 170.0, "fov_deg", f"must be in [10, 170], got {self.fov_deg}"
        )
        _check(self.rate_hz >= 0, "rate_hz", f"must be >= 0, got {self.rate_hz}")
        _check(self.noise_std >= 0, "noise_std", f"must be >= 0, got {self.noise_std}")


@dataclass(frozen=True)
class ForwardCameraConfig:
    """The UGV's hood camera: looks along the car's heading, pitch 0."""

    width: int = 960
    height: int = 540
    fov_deg: float = 110.0
    rate_hz: float = 1.0
    enabled: bool = True
    noise_std: float = 0.0
    mount_forward: float = 1.8
    mount_up: float = 1.3

    def __post_init__(self):
        check_finite(self)
        _check(16 <= self.width <= 8192, "width", f"must be in [16, 8192], got {self.width}")
        _check(16 <= self.height <= 8192, "height", f"must be in [16, 8192], got {self.height}")
        _check(
            10.0 <= self.fov_deg <= 170.0, "fov_deg", f"must be in [10, 170], got {self.fov_deg}"
        )
        _check(self.rate_hz >= 0, "rate_hz", f"must be >= 0, got {self.rate_hz}")
        _check(self.noise_std >= 0, "noise_std", f"must be >= 0, got {self.noise_std}")
        _check(self.mount_up > 0, "mount_up", f"must be > 0, got {self.mount_up}")


TRAFFIC_DENSITIES: dict[str, tuple[float, float]] = {
    "off": (0.0, 0.0),
    "light": (4.0, 0.8),
    "moderate": (10.0, 2.3),
    "heavy": (25.0, 6.0),
}
"""Named traffic densities: (moving cars per km of driving lane outside junctions,
pedestrians per 1000 m^2 of sidewalk). "moderate" gives Town10HD 31 cars and 30
pedestrians (see docs/env.md, "Traffic and pedestrians")."""


@dataclass(frozen=True)
class TrafficConfig:
    """Moving cars and pedestrians, drawn from the episode's seed (see
    :mod:`agc_env.traffic`).

    Attributes:
        density: a key of :data:`TRAFFIC_DENSITIES`; sets the counts from the town's size
            unless ``cars`` / ``pedestrians`` are given. None (the default): the suite's
            traffic (a suite file's ``traffic`` field, see :class:`agc_env.scenario.SuiteTraffic`),
            "moderate" for a suite without one. Setting ``density``, ``cars`` or
            ``pedestrians`` overrides the suite's (see :func:`agc_env.traffic.episode_traffic`).
        cars: moving cars at the start (None: from ``density``).
        pedestrians: pedestrians (None: from ``density``).
        parked_turnover: the chance that each of the town's parked cars pulls out into
            traffic during an episode; as many moving cars look for a free spot and park.
            Needs moving cars (with ``cars=0`` the parked cars stay).
        speed: mean desired speed of the cars, m/s (each car draws +-15 % around it;
            curves and junctions are slower).
        update_hz: how often the cars decide (following, junctions, lane changes); the
            pedestrians decide at half this rate. Between decisions every agent moves at
            constant velocity (1 Hz: SUMO's default step; see docs/performance.md for
            what a decision costs).

    ``cars=0, pedestrians=0`` (or ``density="off"`` without counts) is the static world
    of the first release, bit for bit.
    """

    density: str | None = None
    cars: int | None = None
    pedestrians: int | None = None
    parked_turnover: float = 0.3
    speed: float = 11.0
    update_hz: float = 1.0

    def __post_init__(self):
        check_finite(self)
        _check(
            self.density is None or self.density in TRAFFIC_DENSITIES,
            "density",
            f"must be one of {', '.join(TRAFFIC_DENSITIES)}, got {self.density!r}",
        )
        for name in ("cars", "pedestrians"):
            value = getattr(self, name)
            _check(
                value is None or (isinstance(value, int) and 0 <= value <= 2000),
                name,
                f"must be None or an int in [0, 2000], got {value!r}",
            )
        _check(
            0.0 <= self.parked_turnover <= 1.0,
            "parked_turnover",
            f"must be in [0, 1], got {self.parked_turnover}",
        )
        _check(0.5 <= self.speed <= 30.0, "speed", f"must be in [0.5, 30] m/s, got {self.speed}")
        _check(
            0.2 <= self.update_hz <= 100.0,
            "update_hz",
            f"must be in [0.2, 100] Hz, got {self.update_hz}",
        )


APPEARANCE_DISTRIBUTIONS = ("varied", "fixed")
"""The named appearance distributions (``docs/env.md`` gives their probabilities)."""


@dataclass(frozen=True)
class AppearanceConfig:
    """The look of an episode: light, weather and sensor effects, drawn at reset.

    ``distribution`` names where unset factors come from: ``"varied"`` draws them from
    the episode's seed (daytime, mostly clear, some overcast, fog and rain, the odd
    dusk), ``"fixed"`` leaves them at the first release's look (bit-identical frames).
    A factor given a value holds it under both (``fixed`` with ``fog=0.3``: today's
    look in fog). ``None``: from the distribution.

    Attributes:
        sun_azimuth_deg: direction towards the sun, degrees counter-clockwise from east.
        sun_elevation_deg: the sun's height above the horizon, degrees (0..90).
        exposure: exposure error in stops (EV; +1 doubles the light), in [-3, 3].
        color_temperature: colour of the light as the camera renders it, kelvin
            (6500: neutral; lower is warmer), in [2000, 12000].
        overcast: cloud cover in [0, 1]: softer, fainter sun shadows, a grey sky and,
            when partly cloudy, cloud shadows drifting with the wind.
        fog: fog density in [0, 1] (1: about 60 m visibility): haze by distance in the
            hood view, by altitude in the downward view.
        rain: in [0, 1]: darker wet ground, puddles that mirror the sky, drops on the
            hood camera's lens.
        dusk: in [0, 1]: a low, warm sun and a darker, warmer frame.
        shot_noise: photon noise, grey levels of standard deviation at mid-grey.
        motion_blur: exposure time in milliseconds (0: none); blur grows with speed.
        vignetting: fraction of the light lost in the image corners, in [0, 0.8].
        jpeg_quality: JPEG compression quality in [5, 100] (0: none).
        paint: vary vehicle paint (shades within each colour word, dirt, sheen).
    """

    distribution: str = "varied"
    sun_azimuth_deg: float | None = None
    sun_elevation_deg: float | None = None
    exposure: float | None = None
    color_temperature: float | None = None
    overcast: float | None = None
    fog: float | None = None
    rain: float | None = None
    dusk: float | None = None
    shot_noise: float | None = None
    motion_blur: float | None = None
    vignetting: float | None = None
    jpeg_quality: int | None = None
    paint: bool | None = None

    def __post_init__(self):
        check_finite(self)
        _check(
            self.distribution in APPEARANCE_DISTRIBUTIONS,
            "distribution",
            f"must be one of {APPEARANCE_DISTRIBUTIONS}, got {self.distribution!r}",
        )
        ranges = {
            "sun_elevation_deg": (0.0, 90.0),
            "exposure": (-3.0, 3.0),
            "color_temperature": (2000.0, 12000.0),
            "overcast": (0.0, 1.0),
            "fog": (0.0, 1.0),
            "rain": (0.0, 1.0),
            "dusk": (0.0, 1.0),
            "shot_noise": (0.0, 50.0),
            "motion_blur": (0.0, 100.0),
            "vignetting": (0.0, 0.8),
        }
        for name, (lo, hi) in ranges.items():
            v = getattr(self, name)
            _check(v is None or lo <= v <= hi, name, f"must be in [{lo:g}, {hi:g}], got {v}")
        q = self.jpeg_quality
        _check(
            q is None or q == 0 or 5 <= q <= 100,
            "jpeg_quality",
            f"must be 0 or in [5, 100], got {q}",
        )

    @classmethod
    def named(cls, distribution: str) -> AppearanceConfig:
        """The distribution ``distribution`` with no factor set (``appearance="fixed"``)."""
        return cls(distribution)

    def overrides(self) -> dict[str, Any]:
        """The factors given a value (not drawn), by name."""
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name != "distribution" and getattr(self, f.name) is not None
        }


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of :class:`agc_env.env.AirGroundEnv`.

    Attributes:
        dt: physics step and env step, seconds.
        time_budget: episode limit T_max in seconds (None: the scenario's, 180 s).
        success_radius: eps in metres (None: the scenario's, 5 m).
        termination: ``"both"`` (end when both agents have arrived, the original) or
            ``"either"``.
        uav_altitude: UAV start height above ground (None: the scenario's, 60 m).
        uav_max_speed, uav_max_vz: velocity limits (m/s) that scale the UAV's actions.
        uav_max_accel: horizontal and vertical acceleration limit (m/s^2).
        uav_max_yaw_rate: rad/s.
        observe_goal: include the episode's goal coordinate in observations.
        pose_frame: ``"world"``, or ``"carla_air"`` (UGV in CARLA's frame, UAV in NED
            relative to its spawn; actions in the same frames).
        raster_resolution: metres per pixel of the static town raster.
        appearance: light, weather and sensor effects (:class:`AppearanceConfig`); a
            string names its distribution (``"varied"``, the default, or ``"fixed"``).
        reward_progress, reward_arrival, reward_collision: reward weights (per metre of
            progress, once on first arrival, per collision).
        traffic: moving cars and pedestrians (:class:`TrafficConfig`).
    """

    dt: float = 0.05
    time_budget: float | None = None
    success_radius: float | None = None
    termination: str = "both"
    uav_altitude: float | None = None
    uav_max_speed: float = 5.0
    uav_max_vz: float = 5.0
    uav_max_accel: float = 4.0
    uav_max_yaw_rate: float = math.radians(90.0)
    observe_goal: bool = True
    pose_frame: str = "world"
    raster_resolution: float = 0.1
    reward_progress: float = 0.1
    reward_arrival: float = 10.0
    reward_collision: float = -1.0
    uav_camera: DownwardCameraConfig = field(default_factory=DownwardCameraConfig)
    ugv_camera: ForwardCameraConfig = field(default_factory=ForwardCameraConfig)
    appearance: AppearanceConfig = field(default_factory=AppearanceConfig)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)

    def __post_init__(self):
        if isinstance(self.appearance, (str, Mapping)):  # appearance="fixed", or a dict
            object.__setattr__(
                self, "appearance", coerce(self.appearance, AppearanceConfig, "appearance")
            )
        _check(
            isinstance(self.appearance, AppearanceConfig),
            "appearance",
            f"must be an AppearanceConfig, a dict or one of {APPEARANCE_DISTRIBUTIONS}",
        )
        check_finite(self)  # every numeric field, nested sections included
        _check(0.001 <= self.dt <= 0.5, "dt", f"must be in [0.001, 0.5] s, got {self.dt}")
        _check(
            self.time_budget is None or self.time_budget > 0,
            "time_budget",
            f"must be > 0, got {self.time_budget}",
        )
        _check(
            self.success_radius is None or self.success_radius > 0,
            "success_radius",
            f"must be > 0, got {self.success_radius}",
        )
        _check(
            self.termination in ("both", "either"),
            "termination",
            f"must be 'both' or 'either', got {self.termination!r}",
        )
        _check(
            self.uav_altitude is None or 2.0 <= self.uav_altitude <= 500.0,
            "uav_altitude",
            f"must be in [2, 500] m, got {self.uav_altitude}",
        )
        for name in ("uav_max_speed", "uav_max_vz", "uav_max_accel", "uav_max_yaw_rate"):
            _check(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        _check(
            self.pose_frame in ("world", "carla_air"),
            "pose_frame",
            f"must be 'world' or 'carla_air', got {self.pose_frame!r}",
        )
        _check(
            0.02 <= self.raster_resolution <= 1.0,
            "raster_resolution",
            f"must be in [0.02, 1.0] m/px, got {self.raster_resolution}",
        )

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with ``changes`` applied; keys may be dotted (``"uav_camera.rate_hz"``)."""
        return apply_changes(self, changes)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> EnvConfig:
        return apply_changes(cls(), values)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def apply_changes(obj, changes: dict[str, Any]):
    """Apply ``changes`` (dotted keys, nested dicts allowed) to a frozen dataclass.

    Values are coerced to the field's type where that is unambiguous (``"2"`` -> 2.0 for
    a float field), so ``--set key=value`` strings work. Unknown keys are a
    :class:`ConfigError` that lists the valid ones.
    """
    nested: dict[str, dict[str, Any]] = {}
    flat: dict[str, Any] = {}
    for key, value in changes.items():
        head, _, rest = key.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        elif isinstance(value, dict) and dataclasses.is_dataclass(getattr(obj, head, None)):
            nested.setdefault(head, {}).update(value)
        else:
            flat[head] = value
    fields = {f.name: f for f in dataclasses.fields(obj)}
    hints = typing.get_type_hints(type(obj))
    out: dict[str, Any] = {}
    for key in list(flat) + list(nested):
        if key not in fields:
            raise ConfigError(
                f"{type(obj).__name__} has no field {key!r}; valid fields: {', '.join(fields)}"
            )
    for key, value in flat.items():
        out[key] = coerce(value, hints[key], key)
    for key, sub in nested.items():
        child = out.get(key, getattr(obj, key))  # a section named by a string, then its keys
        if not dataclasses.is_dataclass(child):
            raise ConfigError(f"{key}: is not a nested config")
        try:
            out[key] = apply_changes(child, sub)
        except ConfigError as e:
            raise ConfigError(f"{key}.{e}") from None
    return dataclasses.replace(obj, **out)


def coerce(value: Any, hint: Any, name: str) -> Any:
    """Coerce ``value`` (possibly a string from the command line) to type ``hint``."""
    args = typing.get_args(hint)
    optional = type(None) in args
    base = [a for a in args if a is not type(None)]
    target = base[0] if (optional and len(base) == 1) else hint
    if value is None or (optional and isinstance(value, str) and value.lower() in ("none", "null")):
        if optional:
            return None
        raise ConfigError(f"{name}: must not be None")
    if dataclasses.is_dataclass(target) and isinstance(value, (str, Mapping)):
        # a config section given by name (``appearance="fixed"``) or as a dict
        named = getattr(target, "named", None)
        if isinstance(value, str) and named is None:
            raise ConfigError(f"{name}: is a section; set its fields ({name}.<field>=...)")
        try:
            return named(value) if isinstance(value, str) else apply_changes(target(), dict(value))
        except ConfigError as e:
            raise ConfigError(f"{name}.{e}") from None
    try:
        if target is bool:
            if isinstance(value, str):
                low = value.lower()
                if low in ("1", "true", "yes", "on"):
                    return True
                if low in ("0", "false", "no", "off"):
                    return False
                raise ValueError(value)
            return bool(value)
        if target is int:
            if isinstance(value, float) and not value.is_integer():
                raise ValueError(value)
            return int(value)
        if target is float:
            return float(value)
        if target is str:
            return str(value)
    except (TypeError, ValueError):
        expected = getattr(target, "__name__", target)
        raise ConfigError(f"{name}: expected {expected}, got {value!r}") from None
    return value
