"""Road levels: where roads cross at different heights, each height is a level of its own.

A town with decks (bridges, raised ramps: :class:`~agc_env.town.model.Deck`) has two
levels, the ground (:data:`GROUND`) and the decks (:data:`DECK`). A car is on one of
them: on the deck level while it stands on a deck and on no ground road, on the ground
while on a ground road and on no deck, and where both overlap (on or under a bridge) or
neither (off the road) it keeps the level it came with. Each level is a pymunk
shape-filter category: a car collides only with the shapes of its level and with the
cars on it. Static obstacles (buildings, trees, parked vehicles) stand on the ground;
railings at deck height keep cars on a deck, railings lower than :data:`RAMP_CLEARANCE`
keep ground cars off the ramps' sides; the map border holds on both levels. Towns
without decks have one level and no filters (:meth:`RoadLevels.of` returns None).
"""

from __future__ import annotations

import numpy as np
import pymunk

from agc_env.town.masks import TiledMask
from agc_env.town.model import DECK_HEIGHT, Town

GROUND, DECK = 0, 1
_BITS = (0b01, 0b10)
RAMP_CLEARANCE = 4.5  # m: a raised road lower than this is a wall for cars on the ground
RAILING_RADIUS = 0.15  # m, half-thickness of a railing


class RoadLevels:
    """The levels of a town's roads for one physics world (see the module docstring)."""

    def __init__(self, town: Town):
        self.town = town
        self._ground, self._deck = _level_masks(town)
        self.level: dict[object, int] = {}  # car -> level
        self._railing_level: dict[pymunk.Shape, int] = {}

    @classmethod
    def of(cls, town: Town) -> RoadLevels | None:
        """The levels of ``town``, or None if it has no decks (one level)."""
        return cls(town) if town.decks else None

    def railings(self, body: pymunk.Body) -> list[tuple[list[pymunk.Shape], int]]:
        """Railing segments on ``body`` (the static body) with their level: deck railings
        where the road is a deck, ground railings where it is below the clearance."""
        out = []
        for railing in self.town.railings:
            p, z = np.asarray(railing.points, float), np.asarray(railing.z, float)
            mid = (z[1:] + z[:-1]) / 2
            for level, on in ((DECK, mid >= DECK_HEIGHT), (GROUND, mid < RAMP_CLEARANCE)):
                shapes = [
                    pymunk.Segment(body, tuple(p[i]), tuple(p[i + 1]), RAILING_RADIUS)
                    for i in np.nonzero(on)[0]
                    if np.any(p[i] != p[i + 1])
                ]
                if shapes:
                    for s in shapes:
                        self._railing_level[s] = level
                    out.append((shapes, level))
        return out

    def assign(self, obstacles) -> None:
        """Put every static obstacle shape (``shape -> (key, kind)``) on its level: the
        railings on theirs, the map border on both, everything else on the ground."""
        for shape, (_, kind) in obstacles.items():
            if shape in self._railing_level:
                bits = _BITS[self._railing_level[shape]]
            elif kind == "border":
                continue
            else:
                bits = _BITS[GROUND]
            shape.filter = shape.filter._replace(categories=bits)

    def place(self, car) -> None:
        """Put a new car on the level under it (the ground where both are)."""
        on_ground, on_deck = self._under(car)
        self._set(car, DECK if on_deck and not on_ground else GROUND)

    def update(self, cars) -> None:
        """Move each car to the level it now stands on (see the module docstring)."""
        for car in cars:
            on_ground, on_deck = self._under(car)
            if on_deck != on_ground:
                level = DECK if on_deck else GROUND
                if self.level.get(car) != level:
                    self._set(car, level)

    def _under(self, car) -> tuple[bool, bool]:
        x, y, _ = car.pose
        r, c = self.town.world_to_mask([[x, y]])
        r, c = int(r[0]), int(c[0])
        h, w = self._deck.shape
        if not (0 <= r < h and 0 <= c < w):
            return False, False
        return bool(self._ground[r, c]), bool(self._deck[r, c])

    def _set(self, car, level: int) -> None:
        self.level[car] = level
        shape = car._shape
        shape.filter = shape.filter._replace(categories=_BITS[level], mask=_BITS[level])


def _level_masks(town: Town) -> tuple[TiledMask, TiledMask]:
    """Ground roads (driving and shoulder, not decks) and decks as town masks, cached."""
    cached = town.__dict__.get("_level_masks")
    if cached is None:
        x0, y1, w, h = town._mask_transform
        polys = [*town.lanes.get("driving", []), *town.lanes.get("shoulder", [])]
        ground = TiledMask.rasterize(polys, x0, y1, town.MASK_RESOLUTION, (h, w))
        cached = (ground, town.surface_tiles("deck"))
        town.__dict__["_level_masks"] = cached
    return cached
