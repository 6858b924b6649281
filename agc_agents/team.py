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
from collections.abc import Mapping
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


def list_teams() -> list[str]:
    """The registered team names."""
    return list(TEAMS)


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
    **options: Any,
) -> TeamPolicy:
    """Build team ``name`` (see :func:`list_teams`) answering with ``vlm`` (default: the
    offline VLM); ``uav_vlm`` / ``ugv_vlm`` override it per agent; ``options`` set config
    fields (dotted keys for nested ones, e.g. ``"ugv.tracking.reach_radius"``)."""
    config = team_config(name, **options)
    return TEAMS[name][0](vlm, config, uav_vlm=uav_vlm, ugv_vlm=ugv_vlm)
