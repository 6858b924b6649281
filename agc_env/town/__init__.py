"""Towns: the static world (roads, dressing, road graph) and how to load one."""

from agc_env.town.loader import TownLoadError, TownLoadWarning, load_town
from agc_env.town.model import (
    LANE_TYPES,
    Building,
    Landmark,
    LaneCenterline,
    LoadReport,
    Marking,
    RoadGraph,
    Town,
    Tree,
    Vehicle,
)

__all__ = [
    "LANE_TYPES",
    "Building",
    "Landmark",
    "LaneCenterline",
    "LoadReport",
    "Marking",
    "RoadGraph",
    "Town",
    "TownLoadError",
    "TownLoadWarning",
    "Tree",
    "Vehicle",
    "load_town",
]
