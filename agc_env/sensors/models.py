"""Object geometry: the town's buildings, bridge decks, vehicles and trees as 3D shapes.

Buildings, vehicles and their parts are *lofts* (:class:`Part`): a bottom polygon at
``z0`` joined to a top polygon (same vertex count) at ``z1`` by quad faces. Windows,
windscreens and lights are *decals*: flat quads on a face, drawn right after it. Trees
are a trunk and a spherical crown (:class:`Trees`, as arrays). Shapes are world
geometry and paint only: :mod:`agc_env.sensors.batch` compiles them for the painter.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from agc_env.sensors import palette
from agc_env.town.model import Building, Deck, Town, Vehicle

FLOOR = 3.4  # storey height of the window grid, m
GROUND_FLOOR = 4.2


@dataclass
class Part:
    """One loft. ``face_colors`` (N, 3) or a single colour for the N side faces (face i
    joins vertex i to vertex i+1); ``top_color`` None leaves the top open. ``decals``
    are ``(face index, quad (4, 3) world, colour)``. ``underside`` parts (wheels, the
    underbody) are hidden under a vehicle seen from above unless it is large in the
    image, and skipped then. ``detail`` parts (roof furniture)
    are skipped by cameras that cannot see roofs. ``layer`` orders the parts of one
    object (lower layers first); parts of one layer are ordered by distance."""

    bottom: np.ndarray
    top: np.ndarray
    z0: float
    z1: float
    face_colors: object
    top_color: tuple | None
    layer: int = 0
    outline: tuple | None = None
    outline_width: float = 0.35  # metres
    detail: bool = False
    underside: bool = False
    decals: list = field(default_factory=list)


def _ccw(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return poly if area >= 0 else poly[::-1].copy()


def _hash01(*values: float) -> float:
    """A deterministic pseudo-random number in [0, 1) from some floats."""
    h = 0
    for x in values:
        h = (h * 1_000_003 + int(round(x * 1000))) & 0xFFFFFFFF
    h ^= h >> 13
    h = (h * 0x5BD1E995) & 0xFFFFFFFF
    h ^= h >> 15
    return h / 2**32


def building_parts(b: Building) -> list[Part]:
    """A building: walls with a grid of windows, a roof with a rim, roof furniture."""
    fp = _ccw(np.asarray(b.footprint, float))
    h = float(b.height)
    wall = np.asarray(b.wall_color, float)
    roof = tuple(int(c) for c in b.roof_color)
    rim = palette.mix(roof, (40, 40, 40), 0.35)
    r = _hash01(fp[0, 0], fp[0, 1], h)
    glass = palette.mix(palette.WINDOW, (150, 170, 190), 0.5 * r)
    decals = _window_grid(fp, h, glass, tuple(wall), r)
    parts = [Part(fp, fp, 0.0, h, wall, roof, outline=rim, decals=decals)]
    parts.extend(_roof_units(fp, h, roof, r))
    return parts


DECK_THICKNESS = 0.9  # m, a bridge deck's slab


def deck_parts(d: Deck) -> list[Part]:
    """A piece of bridge deck: a slab of concrete topped with its road surface."""
    fp = _ccw(np.asarray(d.polygon, float))
    top = palette.SURFACE_COLORS.get(d.kind, palette.DRIVING)
    side = np.asarray(palette.CURB, float)
    return [Part(fp, fp, d.z - DECK_THICKNESS, d.z, side, top)]


def _window_grid(fp: np.ndarray, h: float, color, wall, r: float) -> list:
    """Windows as decals on every wall, in one of three facade styles picked per
    building: ribbon windows (one glass band per storey), vertical glass strips (one per
    window column), or a grid (the bands, then wall-coloured piers between the columns).
    A few quads per wall instead of one per window keeps the cv2 calls down."""
    decals: list = []
    if h < 3.0:
        return decals
    win_w = 1.2 + 0.8 * r
    pitch = win_w + 1.0 + 0.6 * _hash01(r, 7.0)
    style = _hash01(r, 11.0)
    levels = [(0.9, min(3.4, h - 0.5))] if h >= 5 else []
    z = GROUND_FLOOR
    while z + FLOOR <= h - 0.4:
        levels.append((z + 0.9, z + 2.5))
        z += FLOOR
    if not levels:
        return decals
    zlo, zhi = levels[0][0], levels[-1][1]
    n = len(fp)
    for i in range(n):
        a, c = fp[i], fp[(i + 1) % n]
        d = c - a
        length = float(np.hypot(*d))
        t = d / max(length, 1e-9)
        out = np.array([t[1], -t[0]]) * 0.04  # just proud of the wall
        k = int((length - 0.8) // pitch)
        if length < 2.5 or k < 1:
            continue
        s0 = (length - k * pitch) / 2 + (pitch - win_w) / 2

        def quad(s_a, s_b, z0, z1, push=1.0, a=a, t=t, out=out):
            q0, q1 = a + t * s_a + out * push, a + t * s_b + out * push
            return np.array([[*q0, z0], [*q1, z0], [*q1, z1], [*q0, z1]])

        if style < 0.35 or len(levels) == 1:  # ribbon windows
            for z0, z1 in levels:
                decals.append((i, quad(0.6, length - 0.6, z0, z1), color))
        elif style < 0.65:  # vertical strips
            for j in range(k):
                s = s0 + j * pitch
                decals.append((i, quad(s, s + win_w, zlo, zhi), color))
        else:  # grid
            for z0, z1 in levels:
                decals.append((i, quad(s0, s0 + (k - 1) * pitch + win_w, z0, z1), color))
            for j in range(k - 1):
                s = s0 + j * pitch + win_w
                decals.append((i, quad(s, s0 + (j + 1) * pitch, zlo, zhi, 1.2), wall))
    return decals


def _roof_units(fp: np.ndarray, h: float, roof, r: float) -> list[Part]:
    """One or two small boxes (air conditioning, stair heads) on larger roofs."""
    x0, y0 = fp.min(axis=0)
    x1, y1 = fp.max(axis=0)
    area = (x1 - x0) * (y1 - y0)
    if area < 200 or h < 6:
        return []
    out = []
    c = fp.mean(axis=0)
    for k in range(1 + int(area > 600)):
        rr = _hash01(r, k + 1.0)
        sx = 1.8 + 2.5 * rr
        sy = 1.5 + 2.0 * _hash01(rr, 3.0)
        off = np.array([(rr - 0.5) * 0.4 * (x1 - x0), (_hash01(rr, 5.0) - 0.5) * 0.4 * (y1 - y0)])
        cc = c + off
        bx = np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) / 2 + cc
        col = palette.mix(palette.ROOFTOP_UNIT, roof, 0.25)
        out.append(Part(bx, bx, h, h + 1.2 + rr, col, col, layer=1, detail=True))
    return out


def _local_to_world(v: Vehicle, pts: np.ndarray) -> np.ndarray:
    c, s = math.cos(v.yaw), math.sin(v.yaw)
    return np.asarray(pts, float) @ np.array([[c, s], [-s, c]]) + (v.x, v.y)


def _rounded_rect(hl: float, hw: float, r: float, n_arc: int = 3) -> np.ndarray:
    """CCW rounded rectangle, local frame; the first face is the front (+x) side."""
    pts = []
    centres = [
        (hl - r, -hw + r, -math.pi / 2),
        (hl - r, hw - r, 0.0),
        (-hl + r, hw - r, math.pi / 2),
        (-hl + r, -hw + r, math.pi),
    ]
    # start at the front-right corner's end so that face 0 is the straight front side
    for cx, cy, a0 in centres:
        for k in range(n_arc + 1):
            a = a0 + (math.pi / 2) * k / n_arc
            pts.append((cx + r * math.cos(a), cy + r * math.sin(a)))
    pts = np.array(pts)
    # rotate so that vertex 0 is the end of the front-right arc: face 0 = front side
    return np.roll(pts, -n_arc, axis=0)


def _box(x0: float, x1: float, hw: float) -> np.ndarray:
    """CCW local box; face 0 = front (+x), 1 = left, 2 = rear, 3 = right."""
    return np.array([[x1, -hw], [x1, hw], [x0, hw], [x0, -hw]], float)


def _face_decal(v: Vehicle, a_loc, b_loc, z0, z1, out: float = 0.03) -> np.ndarray:
    """A decal quad on a vertical face from local point a to b, heights z0..z1."""
    a, b = np.asarray(a_loc, float), np.asarray(b_loc, float)
    t = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    n = np.array([t[1], -t[0]]) * out
    aw, bw = _local_to_world(v, np.stack([a + n, b + n]))
    return np.array([[*aw, z0], [*bw, z0], [*bw, z1], [*aw, z1]])


def _wheels(v: Vehicle, axles: list[float], radius: float, width: float, inset: float) -> list:
    """Wheels as dark boxes at the sides of the given axle positions (local x)."""
    hw = v.width / 2
    out = []
    for ax in axles:
        for side in (-1.0, 1.0):
            yc = side * (hw - inset - width / 2)
            bx = _box(ax - radius, ax + radius, width / 2) + (0.0, yc)
            w = _local_to_world(v, bx)
            out.append(
                Part(w, w, 0.0, 2 * radius, palette.TIRE, palette.TIRE, layer=0, underside=True)
            )
    return out


def vehicle_parts(v: Vehicle) -> list[Part]:
    """A vehicle as lofts: trucks get a cab and a taller, longer cargo box; kind
    ``"pedestrian"`` is a person (:func:`agc_env.sensors.figures.pedestrian_parts`)."""
    if v.kind == "pedestrian":
        from agc_env.sensors.figures import pedestrian_parts

        return pedestrian_parts(v)
    if v.kind == "truck":
        return _truck_parts(v)
    return _car_parts(v, van=v.kind == "van")


def _car_parts(v: Vehicle, van: bool) -> list[Part]:
    L, W, H = v.length, v.width, v.height
    hl, hw = L / 2, W / 2
    paint = tuple(int(c) for c in v.color)
    belt = 0.55 * H if not van else 0.5 * H
    under = _box(-hl + 0.35, hl - 0.35, hw - 0.3)
    body_loc = _rounded_rect(hl, hw, min(0.45, 0.25 * W), 3)
    n_arc = 3
    # faces of the rounded rect: 0 front, n_arc+1 left, 2(n_arc+1) rear, 3(n_arc+1) right
    rear_face = 2 * (n_arc + 1)
    front_face = 0
    body_w = _local_to_world(v, body_loc)
    if van:
        cab_b = _box(-hl + 0.12, 0.22 * L, hw - 0.08)
        cab_t = _box(-hl + 0.16, 0.05 * L, hw - 0.16)
        cab_cols = [palette.GLASS, paint, paint, paint]
    else:
        cab_b = _box(-0.36 * L, 0.17 * L, hw - 0.1)
        cab_t = _box(-0.26 * L, 0.02 * L, hw - 0.22)
        cab_cols = [palette.GLASS, palette.GLASS, palette.GLASS, palette.GLASS]
    lights = []
    for side in (-1, 1):
        y0, y1 = side * (hw - 0.5), side * (hw - 0.15)
        if side < 0:
            y0, y1 = y1, y0
        lights.append(
            (
                front_face,
                _face_decal(v, (hl, y0), (hl, y1), belt - 0.3, belt - 0.1),
                palette.LIGHT_FRONT,
            )
        )
        lights.append(
            (
                rear_face,
                _face_decal(v, (-hl, -y0), (-hl, -y1), belt - 0.3, belt - 0.08),
                palette.LIGHT_REAR,
            )
        )
    axles = [hl - 0.22 * L, -hl + 0.2 * L]
    parts = [
        *_wheels(v, axles, 0.31, 0.22, 0.02),
        Part(
            _local_to_world(v, under),
            _local_to_world(v, under),
            0.12,
            0.34,
            palette.UNDERBODY,
            None,
            layer=0,
            underside=True,
        ),
        Part(body_w, body_w, 0.3, belt, paint, paint, layer=1, decals=lights),
        Part(
            _local_to_world(v, cab_b),
            _local_to_world(v, cab_t),
            belt,
            H,
            np.array(cab_cols, float),
            paint,
            layer=2,
        ),
    ]
    if van:
        # side windows behind the windscreen
        win = [
            (
                1,
                _face_decal(v, (0.2 * L, hw - 0.08), (0.0, hw - 0.08), belt + 0.1, H - 0.2),
                palette.GLASS,
            ),
            (
                3,
                _face_decal(v, (0.0, -hw + 0.08), (0.2 * L, -hw + 0.08), belt + 0.1, H - 0.2),
                palette.GLASS,
            ),
        ]
        parts[2].decals.extend(win)
    return parts


TRUCK_CAB_FRACTION = 0.3
TRUCK_CAB_HEIGHT = 0.8  # of the vehicle height (the cargo box's top)


def _truck_parts(v: Vehicle) -> list[Part]:
    """A cab-over box truck: wheels and chassis, a flat-fronted cab at the front (the
    windscreen on its front face) and a longer, taller cargo box behind a small gap.
    Seen from above, the painted tops span the vehicle's full length."""
    L, W, H = v.length, v.width, v.height
    hl, hw = L / 2, W / 2
    paint = tuple(int(c) for c in v.color)
    rim = palette.mix(paint, (0, 0, 0), 0.3)
    lc = TRUCK_CAB_FRACTION * L
    gap = 0.2
    cab_z0, cab_h = 0.55, TRUCK_CAB_HEIGHT * H
    ws_z0 = cab_z0 + 0.5 * (cab_h - cab_z0)
    under = _box(-hl + 0.2, hl - 0.3, hw - 0.4)
    cab = _box(hl - lc, hl, hw - 0.08)
    cargo = _box(-hl, hl - lc - gap, hw)
    cab_decals = [
        (0, _face_decal(v, (hl, -hw + 0.2), (hl, hw - 0.2), ws_z0, cab_h - 0.12), palette.GLASS),
        (
            0,
            _face_decal(v, (hl, -hw + 0.2), (hl, -hw + 0.55), cab_z0 + 0.2, cab_z0 + 0.4),
            palette.LIGHT_FRONT,
        ),
        (
            0,
            _face_decal(v, (hl, hw - 0.55), (hl, hw - 0.2), cab_z0 + 0.2, cab_z0 + 0.4),
            palette.LIGHT_FRONT,
        ),
        (0, _face_decal(v, (hl, -0.5), (hl, 0.5), cab_z0 + 0.12, ws_z0 - 0.15), palette.TIRE),
        (
            1,
            _face_decal(v, (hl - 0.1, hw - 0.08), (hl - 0.7 * lc, hw - 0.08), ws_z0, cab_h - 0.15),
            palette.GLASS,
        ),
        (
            3,
            _face_decal(
                v, (hl - 0.7 * lc, -hw + 0.08), (hl - 0.1, -hw + 0.08), ws_z0, cab_h - 0.15
            ),
            palette.GLASS,
        ),
    ]
    door = palette.mix(paint, (20, 20, 20), 0.25)
    cargo_decals = [
        (2, _face_decal(v, (-hl, hw - 0.1), (-hl, 0.04), 0.95, H - 0.12), door),
        (2, _face_decal(v, (-hl, -0.04), (-hl, -hw + 0.1), 0.95, H - 0.12), door),
        (2, _face_decal(v, (-hl, hw - 0.05), (-hl, hw - 0.3), 0.78, 0.9, 0.05), palette.LIGHT_REAR),
        (
            2,
            _face_decal(v, (-hl, -hw + 0.3), (-hl, -hw + 0.05), 0.78, 0.9, 0.05),
            palette.LIGHT_REAR,
        ),
    ]
    axles = [hl - 0.75, -hl + 0.95] + ([-hl + 1.95] if L > 6.5 else [])
    cab_w = _local_to_world(v, cab)
    cargo_w = _local_to_world(v, cargo)
    return [
        *_wheels(v, axles, 0.46, 0.32, 0.0),
        Part(
            _local_to_world(v, under),
            _local_to_world(v, under),
            0.3,
            0.8,
            palette.UNDERBODY,
            None,
            layer=0,
            underside=True,
        ),
        Part(
            cab_w,
            cab_w,
            cab_z0,
            cab_h,
            paint,
            paint,
            layer=1,
            outline=rim,
            outline_width=0.06,
            decals=cab_decals,
        ),
        Part(
            cargo_w,
            cargo_w,
            0.75,
            H,
            paint,
            paint,
            layer=1,
            outline=rim,
            outline_width=0.06,
            decals=cargo_decals,
        ),
    ]


@dataclass
class Trees:
    """Trees as arrays: trunk position, crown radius, top height, trunk radius."""

    x: np.ndarray
    y: np.ndarray
    radius: np.ndarray
    height: np.ndarray
    trunk: np.ndarray

    @functools.cached_property
    def crown_t(self) -> np.ndarray:
        """Crown centres as rows x, y, z (3, N)."""
        return np.stack([self.x, self.y, self.height - self.radius])

    def select(self, idx: np.ndarray) -> Trees:
        """The trees ``idx``, in that order."""
        return Trees(self.x[idx], self.y[idx], self.radius[idx], self.height[idx], self.trunk[idx])

    @classmethod
    def of(cls, town: Town) -> Trees:
        t = town.trees
        return cls(
            np.array([a.x for a in t], float),
            np.array([a.y for a in t], float),
            np.array([a.radius for a in t], float),
            np.array([a.height for a in t], float),
            np.array([a.trunk_radius for a in t], float),
        )
