"""Every colour the renderers use, in one place (RGB, 0-255).

Ground surfaces are base colours; :mod:`agc_env.sensors.raster` adds texture on top.
Object colours that come with the town (roofs, walls, vehicle paint) live on the town's
objects; this module holds the rest. The light is :mod:`agc_env.sensors.lighting`.
"""

from __future__ import annotations

RGB = tuple[int, int, int]

# -- ground ------------------------------------------------------------------------------
GROUND: RGB = (92, 96, 76)  # bare earth / scrub outside everything else
GRASS: RGB = (84, 128, 58)
FIELD: RGB = (104, 138, 52)  # a green crop
FIELD_DRY: RGB = (178, 158, 92)  # a ripe one
FOREST: RGB = (44, 78, 38)  # the floor under a wood's canopy
TRACK: RGB = (132, 116, 88)  # farm tracks and yards: bare, trodden earth
PLAZA: RGB = (176, 168, 150)
PARKING: RGB = (88, 89, 92)
WATER: RGB = (62, 108, 142)
DRIVING: RGB = (66, 68, 72)
SHOULDER: RGB = (92, 90, 87)
SIDEWALK: RGB = (170, 165, 152)
MEDIAN: RGB = (92, 130, 66)
CURB: RGB = (204, 201, 192)
GUTTER: RGB = (56, 57, 60)

SURFACE_COLORS: dict[str, RGB] = {
    "ground": GROUND,
    "grass": GRASS,
    "field": FIELD,
    "field_dry": FIELD_DRY,
    "forest": FOREST,
    "track": TRACK,
    "plaza": PLAZA,
    "parking": PARKING,
    "water": WATER,
    "driving": DRIVING,
    "shoulder": SHOULDER,
    "sidewalk": SIDEWALK,
    "median": MEDIAN,
    "curb": CURB,
    "gutter": GUTTER,
}

MARKING_COLORS: dict[str, RGB] = {"white": (232, 232, 226), "yellow": (226, 184, 38)}
CROSSWALK: RGB = (230, 230, 224)
PARKING_LINE: RGB = (210, 210, 204)

# -- objects ------------------------------------------------------------------------------
GLASS: RGB = (44, 58, 74)
WINDOW: RGB = (70, 88, 110)
TIRE: RGB = (26, 26, 28)
UNDERBODY: RGB = (44, 44, 46)
LIGHT_FRONT: RGB = (240, 236, 200)
LIGHT_REAR: RGB = (190, 30, 30)
TREE_CROWN: RGB = (58, 104, 46)
TREE_DARK: RGB = (34, 70, 30)
TREE_LIGHT: RGB = (92, 142, 64)
TRUNK: RGB = (98, 74, 52)
ROOFTOP_UNIT: RGB = (182, 184, 186)

VEHICLE_COLORS: dict[str, RGB] = {
    "red": (196, 30, 32),
    "blue": (32, 72, 196),
    "green": (34, 136, 58),
    "yellow": (236, 198, 30),
    "white": (236, 236, 234),
    "orange": (240, 126, 22),
    "black": (28, 28, 30),
    "silver": (176, 180, 184),
    "grey": (112, 114, 118),
    "brown": (112, 72, 40),
    "purple": (108, 52, 140),
}
"""Paint for each colour word an instruction may use."""

# -- sky and haze (forward camera) ---------------------------------------------------------
SKY_TOP: RGB = (74, 128, 196)
SKY_HORIZON: RGB = (186, 208, 230)
HAZE: RGB = (176, 186, 194)

# -- overview and annotations (the shared-map colours of the contracts) -------------------
UGV_MARK: RGB = (30, 144, 255)
UAV_MARK: RGB = (0, 230, 0)
TARGET_MARK: RGB = (255, 40, 40)
FOOTPRINT: RGB = (0, 230, 0)
TRAJECTORY: dict[str, RGB] = {"ugv": (30, 144, 255), "uav": (0, 200, 0)}
TEXT: RGB = (255, 255, 255)
TEXT_OUTLINE: RGB = (0, 0, 0)


def mix(a, b, t: float) -> RGB:
    """``a`` blended towards ``b`` by ``t`` in [0, 1]."""
    return tuple(int(round(x + (y - x) * t)) for x, y in zip(a, b))  # type: ignore[return-value]
