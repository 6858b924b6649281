"""Teams: AGC-VLN (Algorithm 1 of the paper) and the single-agent baselines, by name.

- ``agc-vln``: the UAV runs 3D-SPF and posts a shared map every decision; the UGV plans
  on the newest map and drives. They share only the UGV's reported pose (the UAV reads
  it as its ``teammate`` observation) and the map.
- ``uav-3dspf``, ``uav-spf``: the UAV alone (the UGV stays parked).
- ``ugv-fpv``: the UGV alone with its hood camera (the UAV hovers).
- ``agc-vln-perceived``: AGC-VLN with nothing drawn or stated from ground truth: GOAL
  at the UAV's own localisation, no pixel coordinates in the path prompt
  (``goal_source="perceived"``, ``coords_in_prompt=False``).

``make_team(name, vlm=..., **options)`` builds one; options are the team config's fields,
dotted for nested ones (``make_team("agc-vln", **{"uav.k_p": 2.0, "annotation": "goal"})``),
coerced from strings so ``--set key=value`` works. Every config's defaults are the
original protocol (docs/protocol.md lists each switch that departs from it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from agc_agents.latency import LatencyConfig
from agc_agents.policy import Hover, Info, Park, Team, TeamPolicy
from agc_agents.shared_map import GOAL_SOURCES, LEVELS, MapBoard, MapPublisher
from agc_agents.uav import SPF, ThreeDSPF, UAVConfig
from agc_agents.ugv import FirstPersonDriver, FPVConfig, MapRoadPlanner, UGVConfig
from agc_agents.vlm.types import VLMClient
from agc_env.config import ConfigError, apply_changes


@dataclass(frozen=True)
class AGCVLNConfig:
    """AGC-VLN's options.

    Attributes:
        annotation: what the map shows: ``none``, ``goal``, ``car_goal``, ``car_goal_line``
            or ``full`` (the original).
        goal_source: ``episode`` (GOAL at the episode's goal coordinate, the original) or
            ``perceived`` (at the UAV's latest localisation of the target).
        coords_in_prompt: state the CAR/GOAL pixels in the path prompt (the original does,
            at every annotation level).
        instruction_in_prompt: send the instruction text to the VLM (the original does not).
        keep_maps: keep every shared map's image in memory (``team.board.history``).
        latency: simulated VLM latency (both agents).
        uav, ugv: the agents' constants.
    """

    annotation: str = "full"
    goal_source: str = "episode"
    coords_in_prompt: bool = True
    instruction_in_prompt: bool = False
    keep_maps: bool = False
    latency: LatencyConfig = field(default_factory=LatencyConfig)
    uav: UAVConfig = field(default_factory=UAVConfig)
    ugv: UGVConfig = field(default_factory=UGVConfig)

    def __post_init__(self):
        if self.annotation not in LEVELS:
            raise ConfigError(f"annotation: must be one of {LEVELS}, got {self.annotation!r}")
        if self.goal_source not in GOAL_SOURCES:
            raise ConfigError(
                f"goal_source: must be one of {GOAL_SOURCES}, got {self.goal_source!r}"
            )


@dataclass(frozen=True)
class PerceivedAGCVLNConfig(AGCVLNConfig):
    """AGC-VLN's options with a perceived GOAL and no pixels in the path prompt."""

    goal_source: str = "perceived"
    coords_in_prompt: bool = False


@dataclass(frozen=True)
class UAVOnlyConfig:
    """Options of the UAV-only baselines (3D-SPF, SPF)."""

    instruction_in_prompt: bool = False
    latency: LatencyConfig = field(default_factory=LatencyConfig)
    uav: UAVConfig = field(default_factory=UAVConfig)


@dataclass(frozen=True)
class UGVOnlyConfig:
    """Options of the UGV-only first-person baseline. ``goal_in_prompt``: each prompt
    states the goal's distance and bearing (ours; the paper does not say its baseline
    had them); False leaves the driver the camera (and the instruction, if sent)."""

    instruction_in_prompt: bool = False
    goal_in_prompt: bool = True
    latency: LatencyConfig = field(default_factory=LatencyConfig)
    ugv: FPVConfig = field(default_factory=FPVConfig)


def _first(*clients: VLMClient | None) -> VLMClient:
    """The first client given, else the default one. (Not the first truthy one: an empty
    cache has ``len`` 0.)"""
    for client in clients:
        if client is not None:
            return client
    return _default_vlm()


def _default_vlm() -> VLMClient:
    from agc_agents.vlm.offline import OfflineVLM

    return OfflineVLM()


class _ConfiguredTeam(Team):
    """A :class:`Team` with a frozen config that goes into its episode log."""

    config: Any

    def extra_log(self) -> dict[str, Any]:
        return {"config": dataclasses.asdict(self.config)}


class AGCVLN(_ConfiguredTeam):
    """The air-ground team: 3D-SPF UAV publishing maps, map-planning UGV.

    ``vlm`` answers both agents unless ``uav_vlm`` / ``ugv_vlm`` are given. ``board``
    holds the maps (``board.history`` has the images when ``keep_maps`` is set).
    """

    def __init__(
        self,
        vlm: VLMClient | None = None,
        config: AGCVLNConfig | None = None,
        uav_vlm: VLMClient | None = None,
        ugv_vlm: VLMClient | None = None,
    ):
        self.config = config or AGCVLNConfig()
        c = self.config
        if vlm is None and (uav_vlm is None or ugv_vlm is None):
            vlm = _default_vlm()
        self.board = MapBoard(keep_images=c.keep_maps)
        self.publisher = MapPublisher(self.board, c.annotation, c.goal_source, c.uav.projection)
        uav = ThreeDSPF(
            _first(uav_vlm, vlm), c.uav, c.latency, c.instruction_in_prompt, self.publisher
        )
        ugv = MapRoadPlanner(
            _first(ugv_vlm, vlm),
            self.board,
            c.ugv,
            c.latency,
            c.coords_in_prompt,
            c.instruction_in_prompt,
        )
        super().__init__({"uav": uav, "ugv": ugv}, name="agc-vln")

    def reset(self, infos: Mapping[str, Info], seed: int | None = None) -> None:
        self.board.reset()
        self.publisher.skipped = 0
        super().reset(infos, seed)

    def extra_log(self) -> dict[str, Any]:
        return {
            **super().extra_log(),
            "maps": list(self.board.records),
            "maps_skipped": self.publisher.skipped,
        }


class UAVOnly(_ConfiguredTeam):
    """The UAV-only 3D-SPF baseline, the UGV parked (``uav_vlm`` overrides ``vlm``)."""

    policy_type: type[ThreeDSPF] = ThreeDSPF
    team_name = "uav-3dspf"

    def __init__(
        self,
        vlm: VLMClient | None = None,
        config: UAVOnlyConfig | None = None,
        uav_vlm: VLMClient | None = None,
        ugv_vlm: VLMClient | None = None,
    ):
        self.config = config or UAVOnlyConfig()
        c = self.config
        vlm = _first(uav_vlm, vlm)
        uav = self.policy_type(vlm, c.uav, c.latency, c.instruction_in_prompt)
        super().__init__({"uav": uav, "ugv": Park()}, name=self.team_name)


class SPFOnly(UAVOnly):
    """The UAV-only planar SPF baseline."""

    policy_type = SPF
    team_name = "uav-spf"


class UGVOnly(_ConfiguredTeam):
    """The UGV-only first-person baseline, the UAV hovering (``ugv_vlm`` overrides ``vlm``)."""

    def __init__(
        self,
        vlm: VLMClient | None = None,
        config: UGVOnlyConfig | None = None,
        uav_vlm: VLMClient | None = None,
        ugv_vlm: VLMClient | None = None,
    ):
        self.config = config or UGVOnlyConfig()
        c = self.config
        vlm = _first(ugv_vlm, vlm)
        ugv = FirstPersonDriver(vlm, c.ugv, c.latency, c.instruction_in_prompt, c.goal_in_prompt)
        super().__init__({"uav": Hover(), "ugv": ugv}, name="ugv-fpv")


TEAMS: dict[str, tuple[type, type]] = {
    "agc-vln": (AGCVLN, AGCVLNConfig),
    "agc-vln-perceived": (AGCVLN, PerceivedAGCVLNConfig),
    "uav-3dspf": (UAVOnly, UAVOnlyConfig),
    "uav-spf": (SPFOnly, UAVOnlyConfig),
    "ugv-fpv": (UGVOnly, UGVOnlyConfig),
}
"""Team name -> (team class, its config class)."""

TeamFactory = Callable[..., Any]
"""``factory(vlm=None, **options)`` returning a :class:`TeamPolicy` (or a mapping of
per-agent policies, made a :class:`Team`)."""

ENTRY_POINT_GROUP = "agc_vln.teams"
"""Installed packages can name their teams here: ``[project.entry-points."agc_vln.teams"]``
``myteam = "mypkg.teams:make"``."""

_REGISTERED: dict[str, TeamFactory] = {}


def register_team(name: str, factory: TeamFactory, *, replace: bool = False) -> None:
    """Make ``factory`` available as team ``name`` to :func:`make_team` and
    ``agc-vln bench --methods name``.

    ``factory(vlm=None, **options)`` gets the benchmark's VLM client (it may ignore it)
    and the ``--set team.KEY=VALUE`` options, and returns a :class:`TeamPolicy`, or a
    mapping of per-agent policies (``{"uav": ..., "ugv": ...}``; functions allowed), which
    becomes a :class:`Team`. The built-in names cannot be replaced; another registered
    name can with ``replace=True``. Process workers rebuild a registered team from the
    factory's ``module:qualname``, so define the factory at the top level of a module.
    """
    if not isinstance(name, str) or not name.strip() or any(c in name for c in ",@ "):
        raise ValueError(f"a team name is a non-empty string without ',', '@' or spaces: {name!r}")
    if name in TEAMS:
        raise ValueError(f"{name!r} is a built-in team; register yours under another name")
    if name in _REGISTERED and not replace and _REGISTERED[name] is not factory:
        raise ValueError(f"team {name!r} is already registered (pass replace=True)")
    if not callable(factory):
        raise TypeError(f"a team factory must be callable, got {factory!r}")
    _REGISTERED[name] = factory


def resolve_factory(ref: str) -> TeamFactory:
    """The callable named by ``"package.module:attr"`` (``attr`` may be dotted). The
    current directory is importable, as for ``python -m``."""
    import importlib
    import os
    import sys

    module, sep, attr = ref.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"a team factory is named 'package.module:function', got {ref!r}")
    if "" not in sys.path and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        obj: Any = importlib.import_module(module)
    except ImportError as e:
        raise ValueError(f"team {ref!r}: cannot import {module!r} ({e})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"team {ref!r}: module {module!r} has no {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"team {ref!r} is not callable")
    return obj


def _entry_point(name: str) -> TeamFactory | None:
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            return ep.load()
    return None


def list_teams() -> list[str]:
    """The team names: built-in, registered, and named by installed packages."""
    from importlib.metadata import entry_points

    names = list(TEAMS) + [n for n in _REGISTERED if n not in TEAMS]
    names += [ep.name for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name not in names]
    return names


def team_factory(name: str, factory: str | None = None) -> TeamFactory:
    """The factory of a user team: registered as ``name``, named by an installed
    package, ``name`` itself as ``module:attr``, or ``factory`` (a ``module:attr``)."""
    fn = _REGISTERED.get(name)
    if fn is None and factory:
        fn = resolve_factory(factory)
    if fn is None and ":" in name:
        fn = resolve_factory(name)
    if fn is None:
        fn = _entry_point(name)
    if fn is None:
        raise KeyError(f"unknown team {name!r}; known: {', '.join(list_teams())}")
    return fn


def factory_path(name: str) -> str | None:
    """``module:qualname`` of a registered team's factory, if a worker process can import
    it by that name (None for built-in names and for nested or lambda factories)."""
    fn = _REGISTERED.get(name)
    module, qualname = getattr(fn, "__module__", None), getattr(fn, "__qualname__", "")
    if fn is None or not module or "<" in qualname:
        return None
    return f"{module}:{qualname}"


def check_team_options(name: str, options: dict[str, Any], factory: str | None = None) -> None:
    """Raise ``ValueError`` if team ``name`` does not take ``options`` (checked without
    building the team: the config for a built-in team, the signature for a factory)."""
    import inspect

    if name in TEAMS:
        try:
            team_config(name, **options)
        except ConfigError as e:
            raise ValueError(f"{name}: {e}") from None
        return
    try:
        fn = team_factory(name, factory)
    except KeyError as e:
        raise ValueError(str(e.args[0])) from None
    try:
        inspect.signature(fn).bind(vlm=None, **options)
    except TypeError as e:
        raise ValueError(f"team {name!r} does not take options {sorted(options)}: {e}") from None
    except ValueError:  # no signature to inspect (a builtin): let the call decide
        pass


def team_config(name: str, **options: Any):
    """The config of team ``name`` with ``options`` applied (dotted keys, string values)."""
    if name not in TEAMS:
        raise KeyError(f"unknown team {name!r}; known: {', '.join(TEAMS)}")
    return apply_changes(TEAMS[name][1](), options)


def make_team(
    name: str,
    vlm: VLMClient | None = None,
    *,
    uav_vlm: VLMClient | None = None,
    ugv_vlm: VLMClient | None = None,
    factory: str | None = None,
    **options: Any,
) -> TeamPolicy:
    """Build team ``name`` (see :func:`list_teams`) answering with ``vlm`` (default: the
    offline VLM); ``uav_vlm`` / ``ugv_vlm`` override it per agent; ``options`` set config
    fields (dotted keys for nested ones, e.g. ``"ugv.tracking.reach_radius"``).

    ``name`` may also be a team registered with :func:`register_team`, one an installed
    package names (entry point group :data:`ENTRY_POINT_GROUP`), or a factory's
    ``"module:attr"``; ``factory`` is the ``module:attr`` to fall back on when ``name``
    is not registered in this process.
    """
    if name in TEAMS:
        config = team_config(name, **options)
        return TEAMS[name][0](vlm, config, uav_vlm=uav_vlm, ugv_vlm=ugv_vlm)
    fn = team_factory(name, factory)
    extra = {k: v for k, v in (("uav_vlm", uav_vlm), ("ugv_vlm", ugv_vlm)) if v is not None}
    team = fn(vlm=vlm, **extra, **options)
    if isinstance(team, Mapping):
        team = Team(team, name=name)
    if not (callable(getattr(team, "act", None)) and callable(getattr(team, "reset", None))):
        raise TypeError(
            f"team {name!r}: the factory returned {team!r}, which is neither a team "
            "(reset(infos) and act(observations, infos)) nor a mapping of per-agent policies"
        )
    return team
