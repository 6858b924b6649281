"""3D shapes of the town's objects and a painter that draws them through a pinhole.

Buildings, vehicles and their parts are *lofts*: a bottom polygon at ``z0`` joined to a
top polygon (same vertex count) at ``z1`` by quad faces. Windows, windscreens and lights
are *decals*: flat quads on a face, drawn right after it. Trees are a trunk and a
spherical crown. Both cameras are pinholes (the downward camera looks down, the forward
camera along the car), so one painter serves both: objects are sorted far to near by
the horizontal distance from the camera, back faces are culled, faces crossing the near
plane are clipped in camera coordinates.

Shapes are compiled into flat numpy arrays (:class:`Batch`) so that one frame projects
every vertex in a few vectorised operations; only visible faces reach cv2.
"""

from __future__ import annotations

import collections
import functools
import math
import threading
from dataclasses import dataclass, field
from typing import ClassVar

import cv2
import numpy as np

from agc_env.sensors import palette
from agc_env.sensors.raster import town_key
from agc_env.town.model import Building, Town, Vehicle

SHIFT = 4  # sub-pixel bits for cv2 drawing
_SCALE = 1 << SHIFT
_UP_LIGHT = palette.AMBIENT + palette.DIFFUSE * max(0.0, float(palette.SUN[2]))

SMALL_FACE_PX = 30.0  # faces smaller than this (px^2) are drawn without anti-aliasing
LINE = (cv2.LINE_8, cv2.LINE_AA)
FLOOR = 3.4  # storey height of the window grid, m
GROUND_FLOOR = 4.2


def lit(color, normals) -> np.ndarray:
    """Colours (N, 3) uint8 of surfaces with ``normals`` (N, 3), normalised so that a
    flat, upward-facing surface shows exactly ``color`` (roofs and paint read true)."""
    n = np.atleast_2d(np.asarray(normals, float))
    lam = palette.AMBIENT + palette.DIFFUSE * np.clip(n @ palette.SUN, 0.0, 1.0)
    col = np.broadcast_to(np.asarray(color, float).reshape(-1, 3), (len(n), 3))
    return np.clip(np.rint(col * (lam / _UP_LIGHT)[:, None]), 0, 255).astype(np.uint8)


@dataclass
class Part:
    """One loft. ``face_colors`` (N, 3) or a single colour for the N side faces (face i
    joins vertex i to vertex i+1); ``top_color`` None leaves the top open. ``decals``
    are ``(face index, quad (4, 3) world, colour)``. ``detail`` parts (roof furniture)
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
    decals: list = field(default_factory=list)


@dataclass
class Batch:
    """Compiled parts of many objects (see :func:`compile_parts`). Vertex ``i`` of a
    solid is also its side face ``i`` (from vertex i to ``nxt[i]``)."""

    bottom: np.ndarray  # (V, 3) x, y, z0
    top: np.ndarray  # (V, 3) x, y, z1
    nxt: np.ndarray  # (V,) index of the next vertex of the same solid
    normal: np.ndarray  # (V, 3) outward face normals
    face_color: np.ndarray  # (V, 3) uint8, lit
    start: np.ndarray  # (S + 1,) vertex offsets of solids
    top_color: np.ndarray  # (S, 3) uint8
    has_top: np.ndarray  # (S,) bool
    outline: np.ndarray  # (S, 3) uint8
    has_outline: np.ndarray  # (S,) bool
    outline_width: np.ndarray  # (S,) metres
    detail: np.ndarray  # (S,) bool
    layer: np.ndarray  # (S,) int
    convex: np.ndarray  # (S,) bool
    gstart: np.ndarray  # (G + 1,) solid offsets of groups (objects)
    decal_quad: np.ndarray  # (D, 4, 3)
    decal_color: np.ndarray  # (D, 3) uint8
    decal_face: np.ndarray  # (D,) the face (vertex index) each decal sits on, sorted

    @property
    def n_groups(self) -> int:
        return len(self.gstart) - 1

    @functools.cached_property
    def solid_info(self) -> list[tuple]:
        """Per solid, as Python values: first and end vertex, convex, has a top, top
        height, outline colour (or None), outline width, top colour."""
        st = self.start.tolist()
        return [
            (
                st[s],
                st[s + 1],
                bool(self.convex[s]),
                bool(self.has_top[s]),
                float(self.top[st[s], 2]) if st[s + 1] > st[s] else 0.0,
                self.outline[s].tolist() if self.has_outline[s] else None,
                float(self.outline_width[s]),
                self.top_color[s].tolist(),
            )
            for s in range(len(st) - 1)
        ]


def _is_convex(poly: np.ndarray) -> bool:
    d = np.roll(poly, -1, axis=0) - poly
    cross = d[:, 0] * np.roll(d, -1, axis=0)[:, 1] - d[:, 1] * np.roll(d, -1, axis=0)[:, 0]
    return bool(np.all(cross >= -1e-9))


def _ccw(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return poly if area >= 0 else poly[::-1].copy()


def compile_parts(groups: list[list[Part]]) -> Batch:
    """Flatten objects (each a list of parts) into a :class:`Batch`."""
    bottoms, tops, nxts, normals, fcols = [], [], [], [], []
    start, top_c, has_top, outl, has_outl, detail, layer, convex = [0], [], [], [], [], [], [], []
    outl_w = []
    gstart = [0]
    decals: list[tuple[int, np.ndarray, tuple]] = []
    v = 0
    for parts in groups:
        for p in parts:
            b = np.asarray(p.bottom, float)
            t = np.asarray(p.top, float)
            n = len(b)
            idx = np.arange(n)
            b3 = np.column_stack([b, np.full(n, p.z0)])
            t3 = np.column_stack([t, np.full(n, p.z1)])
            bn, tn = b3[(idx + 1) % n], t3[(idx + 1) % n]
            nrm = np.cross(bn - b3, t3 - b3) + np.cross(tn - bn, t3 - bn)
            nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
            bottoms.append(b3)
            tops.append(t3)
            nxts.append(v + (idx + 1) % n)
            normals.append(nrm)
            fc = np.asarray(p.face_colors, float)
            fcols.append(lit(fc if fc.ndim == 2 else fc[None], nrm))
            top_c.append(p.top_color if p.top_color is not None else (0, 0, 0))
            has_top.append(p.top_color is not None)
            outl.append(p.outline if p.outline is not None else (0, 0, 0))
            has_outl.append(p.outline is not None)
            outl_w.append(p.outline_width)
            detail.append(p.detail)
            layer.append(p.layer)
            convex.append(_is_convex(b) and _is_convex(t))
            for face, quad, col in p.decals:
                decals.append((v + face, np.asarray(quad, float), col))
            v += n
            start.append(v)
        gstart.append(len(start) - 1)
    if decals:
        decals.sort(key=lambda d: d[0])
        face_of = np.array([d[0] for d in decals])
        dquad = np.stack([d[1] for d in decals])
        dcol = lit(np.array([d[2] for d in decals], float), np.concatenate(normals)[face_of])
    else:
        face_of = np.zeros(0, int)
        dquad = np.zeros((0, 4, 3))
        dcol = np.zeros((0, 3), np.uint8)

    def cat(xs, shape, dtype=float):
        return np.concatenate(xs).astype(dtype) if xs else np.zeros(shape, dtype)

    return Batch(
        bottom=cat(bottoms, (0, 3)),
        top=cat(tops, (0, 3)),
        nxt=cat(nxts, (0,), np.int64),
        normal=cat(normals, (0, 3)),
        face_color=cat(fcols, (0, 3), np.uint8),
        start=np.array(start, np.int64),
        top_color=np.array(top_c, np.uint8).reshape(-1, 3),
        has_top=np.array(has_top, bool),
        outline=np.array(outl, np.uint8).reshape(-1, 3),
        has_outline=np.array(has_outl, bool),
        outline_width=np.array(outl_w, float),
        detail=np.array(detail, bool),
        layer=np.array(layer, np.int64),
        convex=np.array(convex, bool),
        gstart=np.array(gstart, np.int64),
        decal_quad=dquad,
        decal_color=dcol,
        decal_face=np.asarray(face_of, np.int64),
    )


# -- shapes -------------------------------------------------------------------------------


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
            out.append(Part(w, w, 0.0, 2 * radius, palette.TIRE, palette.TIRE, layer=0))
    return out


def vehicle_parts(v: Vehicle) -> list[Part]:
    """A vehicle as lofts: trucks get a cab and a taller, longer cargo box."""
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


def _slanted_decal(v, bot, top, face, z0, z1, f0, f1, inset) -> np.ndarray:
    """A decal on face ``face`` of a loft between heights fractions f0..f1, inset
    laterally by ``inset`` m, pushed 3 cm out of the face."""
    n = len(bot)
    a0, a1 = bot[face], bot[(face + 1) % n]
    b0, b1 = top[face], top[(face + 1) % n]
    pts = []
    for f, s in ((f0, 0), (f0, 1), (f1, 1), (f1, 0)):
        p0 = a0 + (b0 - a0) * f
        p1 = a1 + (b1 - a1) * f
        t = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-9)
        p = p0 + t * inset if s == 0 else p1 - t * inset
        pts.append((*(p + np.array([t[1], -t[0]]) * 0.03), z0 + (z1 - z0) * f))
    pts = np.array(pts)
    pts[:, :2] = _local_to_world(v, pts[:, :2])
    return pts


@functools.lru_cache(maxsize=1024)
def _vehicle_batch(v: Vehicle) -> Batch:
    return compile_parts([vehicle_parts(v)])


def concat_batches(batches: list[Batch]) -> Batch:
    """One batch holding the objects of several."""
    if len(batches) == 1:
        return batches[0]
    voff = np.cumsum([0] + [len(b.bottom) for b in batches[:-1]])
    soff = np.cumsum([0] + [len(b.start) - 1 for b in batches[:-1]])

    def cat(name):
        return np.concatenate([getattr(b, name) for b in batches])

    return Batch(
        bottom=cat("bottom"),
        top=cat("top"),
        nxt=np.concatenate([b.nxt + o for b, o in zip(batches, voff)]),
        normal=cat("normal"),
        face_color=cat("face_color"),
        start=np.concatenate([[0]] + [b.start[1:] + o for b, o in zip(batches, voff)]).astype(
            np.int64
        ),
        top_color=cat("top_color"),
        has_top=cat("has_top"),
        outline=cat("outline"),
        has_outline=cat("has_outline"),
        outline_width=cat("outline_width"),
        detail=cat("detail"),
        layer=cat("layer"),
        convex=cat("convex"),
        gstart=np.concatenate([[0]] + [b.gstart[1:] + o for b, o in zip(batches, soff)]).astype(
            np.int64
        ),
        decal_quad=cat("decal_quad"),
        decal_color=cat("decal_color"),
        decal_face=np.concatenate([b.decal_face + o for b, o in zip(batches, voff)]),
    )


def _batch_of(v: Vehicle) -> Batch:
    try:
        return _vehicle_batch(v)
    except TypeError:  # an unhashable field (a list or array colour): no caching
        return compile_parts([vehicle_parts(v)])


def vehicles_batch(vehicles) -> Batch | None:
    """A batch of the given vehicles (compiled shapes are cached per vehicle)."""
    vs = list(vehicles)
    if not vs:
        return None
    return concat_batches([_batch_of(v) for v in vs])


@dataclass
class Trees:
    """Trees as arrays: trunk position, crown radius, top height, trunk radius."""

    x: np.ndarray
    y: np.ndarray
    radius: np.ndarray
    height: np.ndarray
    trunk: np.ndarray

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


@dataclass
class Scene:
    """The static 3D content of a town: buildings and parked vehicles, trees."""

    batch: Batch
    trees: Trees

    _cache: ClassVar[collections.OrderedDict] = collections.OrderedDict()
    _lock: ClassVar[threading.Lock] = threading.Lock()

    @classmethod
    def for_town(cls, town: Town) -> Scene:
        """The compiled scene of ``town``, built on first use and cached."""
        key = town_key(town)
        with cls._lock:
            hit = cls._cache.get(key)
            if hit is not None:
                cls._cache.move_to_end(key)
                return hit
        groups = [building_parts(b) for b in town.buildings]
        groups += [vehicle_parts(v) for v in town.parked]
        scene = cls(compile_parts(groups), Trees.of(town))
        with cls._lock:
            cls._cache[key] = scene
            while len(cls._cache) > 6:
                cls._cache.popitem(last=False)
        return scene


# -- the painter ----------------------------------------------------------------------------


@dataclass
class View:
    """A pinhole view: camera centre ``C`` (3,), rotation ``R`` (rows = camera x right,
    y down, z forward, in world axes), focal length ``f`` px, image size, options."""

    C: np.ndarray
    R: np.ndarray
    f: float
    width: int
    height: int
    near: float = 0.3
    far: float = 1e9  # cull objects whose nearest point is farther (horizontal metres)
    fog: object = None  # callable distance (m) -> blend factor towards HAZE, or None
    details: bool = True  # draw roof furniture and roof rims
    trunks: bool = True
    min_face_px: float = 0.6  # cull faces whose projected area is smaller (px^2)
    min_decal_face_px: float = 60.0  # draw decals only on faces at least this big
    min_decal_px: float = 6.0  # and only decals at least this big (px^2)

    def to_camera(self, P: np.ndarray) -> np.ndarray:
        return (P - self.C) @ self.R.T

    def project(self, Pc: np.ndarray) -> np.ndarray:
        z = np.maximum(Pc[..., 2], 1e-6)
        u = self.width / 2 + self.f * Pc[..., 0] / z
        v = self.height / 2 + self.f * Pc[..., 1] / z
        return np.stack([u, v], axis=-1)


def _fx(uv: np.ndarray) -> np.ndarray:
    """Continuous pixel coords -> cv2 fixed-point pixel-index coords (int32)."""
    return np.rint((uv - 0.5) * _SCALE).astype(np.int32)


def _clip_near(poly_c: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a camera-frame polygon (N, 3) against z >= near."""
    out = []
    n = len(poly_c)
    for i in range(n):
        a, b = poly_c[i], poly_c[(i + 1) % n]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


def _clip_quads_near(qc: np.ndarray, near: float) -> tuple[np.ndarray, np.ndarray]:
    """Sutherland-Hodgman for many camera-frame quads (K, 4, 3) against z >= near:
    up to 8 vertices per quad, ``(points (K, 8, 3), valid (K, 8))``."""
    a = qc
    b = np.roll(qc, -1, axis=1)
    ina = a[..., 2] >= near
    inb = np.roll(ina, -1, axis=1)
    dz = b[..., 2] - a[..., 2]
    t = np.where(np.abs(dz) > 1e-12, (near - a[..., 2]) / np.where(dz == 0, 1, dz), 0.0)
    inter = a + t[..., None] * (b - a)
    pts = np.stack([a, inter], axis=2).reshape(len(qc), 8, 3)
    valid = np.stack([ina, ina != inb], axis=2).reshape(len(qc), 8)
    return pts, valid


def _fog_colors(colors: np.ndarray, k: np.ndarray | None) -> np.ndarray:
    """Colours (N, 3) blended towards the haze by factors ``k`` (N,), as uint8."""
    if k is None:
        return colors
    haze = np.asarray(palette.HAZE, np.float32)
    c = colors.astype(np.float32)
    return np.rint(c + (haze - c) * np.clip(k, 0, 1)[:, None].astype(np.float32)).astype(np.uint8)


_LIMIT = 1e6  # clamp projected coordinates (px) so that fixed-point values fit in int32


class _BatchFrame:
    """Per-frame projections of one batch in one view."""

    def __init__(self, view: View, b: Batch):
        self.view = view
        self.b = b
        cb = view.to_camera(b.bottom)
        ct = view.to_camera(b.top)
        self.cb, self.ct = cb, ct
        ub = np.clip(view.project(cb), -_LIMIT, _LIMIT)
        ut = np.clip(view.project(ct), -_LIMIT, _LIMIT)
        nx = b.nxt
        fb, ft = _fx(ub), _fx(ut)
        self.ft = ft
        self.quads = np.stack([fb, fb[nx], ft[nx], ft], axis=1)
        near = view.near
        front_b = cb[:, 2] >= near
        self.front_t = ct[:, 2] >= near
        C = view.C
        # front-facing test in 3D (robust also for faces crossing the near plane)
        self.facing = np.einsum("ij,ij->i", b.normal, C - b.bottom) > 1e-9
        # horizontal distance of the camera to each face's base segment
        a2 = b.bottom[:, :2]
        d = b.bottom[nx, :2] - a2
        t = np.clip(np.einsum("ij,ij->i", C[:2] - a2, d) / np.maximum((d * d).sum(1), 1e-12), 0, 1)
        self.face_dist = np.linalg.norm(a2 + d * t[:, None] - C[:2], axis=1)
        # projected face area (valid where all four corners are in front)
        q = np.stack([ub, ub[nx], ut[nx], ut], axis=1)
        x, y = q[..., 0], q[..., 1]
        self.face_area = 0.5 * np.abs(
            np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)
        )
        self.face_front = front_b & front_b[nx] & self.front_t & self.front_t[nx]
        fog = view.fog
        self.fog_k = fog(self.face_dist) if fog is not None else None
        self.face_col = _fog_colors(b.face_color, self.fog_k)
        self.decals: dict[int, list[tuple[np.ndarray, list]]] = {}
        self.solid_dist: list[float] | None = None
        self.clipped: dict[int, np.ndarray] = {}

    def visible_groups(self) -> list[tuple[float, int]]:
        """``(distance, group)`` of the groups that may be in view; also projects the
        decals of their visible faces."""
        b, v = self.b, self.view
        if len(b.bottom) == 0:
            return []
        tx = v.width / 2 / v.f * 1.02
        ty = v.height / 2 / v.f * 1.02
        allc = np.concatenate([self.cb, self.ct])
        x, y, z = allc[:, 0], allc[:, 1], allc[:, 2]
        pos = z > 0
        flags = np.stack(
            [
                z < v.near,
                pos & (x > tx * z),
                pos & (x < -tx * z),
                pos & (y > ty * z),
                pos & (y < -ty * z),
            ],
            axis=1,
        )
        nv = len(b.bottom)
        vstart = b.start[b.gstart[:-1]]
        # a group is out if all its vertices (bottom and top) share one outside flag
        out_b = np.logical_and.reduceat(flags[:nv], vstart, axis=0)
        out_t = np.logical_and.reduceat(flags[nv:], vstart, axis=0)
        out = np.any(out_b & out_t, axis=1)
        gdist = np.minimum.reduceat(self.face_dist, vstart)
        keep = ~out & (gdist <= v.far)
        groups = np.nonzero(keep)[0]
        if len(groups):
            gcount = np.diff(b.start[b.gstart])
            vis = np.repeat(keep, gcount)
            self._clip_faces(vis)
            self._prepare_faces(vis)
            if len(b.decal_face):
                self._project_decals(vis)
        return list(zip(gdist[groups].tolist(), groups.tolist()))

    def _clip_faces(self, vis: np.ndarray) -> None:
        """Clip the visible faces that cross the near plane, all at once."""
        b, v = self.b, self.view
        faces = np.flatnonzero(vis & self.facing & ~self.face_front)
        if not len(faces):
            return
        nx = b.nxt[faces]
        qc = np.stack([self.cb[faces], self.cb[nx], self.ct[nx], self.ct[faces]], axis=1)
        cp, valid = _clip_quads_near(qc, v.near)
        cfx = _fx(np.clip(v.project(cp), -_LIMIT, _LIMIT))
        self.clipped = {i: cfx[j][valid[j]] for j, i in enumerate(faces.tolist())}

    def _project_decals(self, vis: np.ndarray) -> None:
        b, v = self.b, self.view
        big = ~self.face_front | (self.face_area >= v.min_decal_face_px)
        sel = vis & self.facing & big
        dsel = np.nonzero(sel[b.decal_face])[0]
        if not len(dsel):
            return
        qc = v.to_camera(b.decal_quad[dsel].reshape(-1, 3)).reshape(-1, 4, 3)
        inside = qc[..., 2] >= v.near
        whole = inside.all(axis=1)
        part = inside.any(axis=1) & ~whole
        keep = whole | part
        dsel, qc, whole = dsel[keep], qc[keep], whole[keep]
        if not len(dsel):
            return
        uv = np.clip(v.project(qc), -_LIMIT, _LIMIT)
        # decals that would cover only a few pixels, or less than a pixel across, are
        # noise: drop them
        x, y = uv[..., 0], uv[..., 1]
        area = 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, 1))
        longest = np.linalg.norm(uv - np.roll(uv, -1, axis=1), axis=2).max(axis=1)
        big = ~whole | ((area >= v.min_decal_px) & (area >= longest))
        dsel, qc, whole, uv = dsel[big], qc[big], whole[big], uv[big]
        if not len(dsel):
            return
        pts: list = list(_fx(uv))
        cross = np.flatnonzero(~whole)
        if len(cross):  # decals crossing the near plane, clipped all at once
            cp, valid = _clip_quads_near(qc[cross], v.near)
            cfx = _fx(np.clip(v.project(cp), -_LIMIT, _LIMIT))
            for j, k in enumerate(cross.tolist()):
                pts[k] = cfx[j][valid[j]]
        faces = b.decal_face[dsel]
        k = self.fog_k[faces] if self.fog_k is not None else None
        cols = _fog_colors(b.decal_color[dsel], k)
        # runs of one colour on one face share their colour tuple
        change = (np.diff(faces) != 0) | np.any(np.diff(cols.astype(np.int16), axis=0) != 0, axis=1)
        cuts = np.concatenate([[0], np.flatnonzero(change) + 1, [len(faces)]]).tolist()
        decals = self.decals
        for s0, s1 in zip(cuts[:-1], cuts[1:]):
            decals.setdefault(int(faces[s0]), []).append((pts[s0:s1], cols[s0].tolist()))

    def draw_group(self, img: np.ndarray, g: int) -> None:
        b, v = self.b, self.view
        s0, s1 = int(b.gstart[g]), int(b.gstart[g + 1])
        if s1 - s0 == 1:
            self._draw_solid(img, s0)
            return
        if self.solid_dist is None:
            counts = np.diff(b.start)
            self.solid_dist = (np.add.reduceat(self.face_dist, b.start[:-1]) / counts).tolist()
        dist = self.solid_dist
        order = [
            (int(b.layer[s]), -dist[s], s) for s in range(s0, s1) if v.details or not b.detail[s]
        ]
        for _, _, s in sorted(order):
            self._draw_solid(img, s)

    def _prepare_faces(self, vis: np.ndarray) -> None:
        """Per-frame lists of the faces to draw (visible, facing, big enough), so that
        the drawing loop touches only Python objects."""
        b, v = self.b, self.view
        ok = vis & self.facing & (~self.face_front | (self.face_area >= v.min_face_px))
        fl = np.flatnonzero(ok)
        self._fl = fl.tolist()
        self._lo = np.searchsorted(fl, b.start).tolist()
        self._front = self.face_front[fl].tolist()
        self._aa = (self.face_area[fl] > SMALL_FACE_PX).tolist()
        self._col = self.face_col[fl].tolist()

    def _draw_solid(self, img: np.ndarray, s: int) -> None:
        b, v = self.b, self.view
        i0, i1, convex, has_top, top_z, outline, outline_w, top_col = b.solid_info[s]
        js = range(self._lo[s], self._lo[s + 1])
        fl = self._fl
        if not convex and len(js) > 1:
            js = sorted(js, key=lambda j: -self.face_dist[fl[j]])
        quads, front, aa, cols, decals = self.quads, self._front, self._aa, self._col, self.decals
        for j in js:
            i = fl[j]
            if front[j]:
                # anti-aliasing costs most on small faces, where it shows least
                cv2.fillConvexPoly(img, quads[i], cols[j], LINE[aa[j]], SHIFT)
            else:
                poly = self.clipped.get(i)
                if poly is None or len(poly) < 3:
                    continue
                cv2.fillConvexPoly(img, poly, cols[j], cv2.LINE_AA, SHIFT)
            # (cv2.fillPoly is far slower per pixel than fillConvexPoly: one call per quad)
            for pts, dcol in decals.get(i, ()):
                line = cv2.LINE_AA if len(pts) == 1 else cv2.LINE_8
                for q in pts:
                    cv2.fillConvexPoly(img, q, dcol, line, SHIFT)
        if has_top and v.C[2] > top_z:
            if self.fog_k is not None:
                k = self.fog_k[i0:i1].min(keepdims=True)
                top_col = _fog_colors(b.top_color[s : s + 1], k)[0].tolist()
            if self.front_t[i0:i1].all():
                pts = self.ft[i0:i1]
                if convex:
                    cv2.fillConvexPoly(img, pts, top_col, cv2.LINE_AA, SHIFT)
                else:
                    cv2.fillPoly(img, [pts], top_col, cv2.LINE_AA, SHIFT)
                if outline is not None and v.details:
                    depth = max(float(self.ct[i0, 2]), 1e-3)
                    th = max(1, int(round(outline_w * v.f / depth)))
                    cv2.polylines(img, [pts], True, outline, th, cv2.LINE_8, SHIFT)
            else:
                poly = _clip_near(self.ct[i0:i1], v.near)
                if len(poly) >= 3:
                    pts = _fx(np.clip(v.project(poly), -_LIMIT, _LIMIT))
                    cv2.fillPoly(img, [pts], top_col, cv2.LINE_AA, SHIFT)


class _TreeFrame:
    """Per-frame projections of the trees: crowns as shaded discs, trunks as quads."""

    RINGS = (
        (palette.TREE_DARK, 1.0, 0.0),
        (palette.TREE_CROWN, 0.82, 0.14),
        (palette.TREE_LIGHT, 0.42, 0.4),
    )

    MIN_RADIUS = (_SCALE // 2, 2 * _SCALE, 2 * _SCALE)  # per ring, fixed-point px

    def __init__(self, view: View, trees: Trees):
        self.items: list[tuple[float, int]] = []
        if len(trees.x) == 0:
            return
        v = view
        r = trees.radius
        crown = np.column_stack([trees.x, trees.y, trees.height - r])
        cc = v.to_camera(crown)
        dist = np.hypot(trees.x - v.C[0], trees.y - v.C[1])
        tx = v.width / 2 / v.f
        ty = v.height / 2 / v.f
        z = cc[:, 2]
        ok = z > v.near + 0.5 * r
        ok &= np.abs(cc[:, 0]) - r < tx * z + r
        ok &= cc[:, 1] - r < ty * z + r
        ok &= -cc[:, 1] - r < ty * z + (trees.height if v.trunks else r)
        ok &= dist - r <= v.far
        idx = np.flatnonzero(ok)
        if not len(idx):
            return
        cc, r = cc[idx], r[idx]
        uv = v.project(cc)
        rad = v.f * r / cc[:, 2]
        # the lit side of a crown faces the sun: its direction in the image
        sun_uv = v.project(v.to_camera(crown[idx] + palette.SUN * (0.5 * r[:, None])))
        d = sun_uv - uv
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        k = v.fog(dist[idx]) if v.fog is not None else None
        self.discs = []
        for col, fr, off in self.RINGS:
            c = _fx(np.clip(uv + d * (off * rad)[:, None], -_LIMIT, _LIMIT))
            rr = np.rint(rad * fr * _SCALE).astype(np.int64)
            cols = _fog_colors(np.tile(np.array(col, np.uint8), (len(idx), 1)), k)
            self.discs.append((c.tolist(), rr.tolist(), cols.tolist()))
        self.trunks = None
        if v.trunks:
            side = v.R[0, :2] / max(np.linalg.norm(v.R[0, :2]), 1e-9)
            base = np.column_stack([trees.x[idx], trees.y[idx]])
            tr = trees.trunk[idx][:, None]
            zt = (trees.height[idx] - r)[:, None]
            lo, hi = base - side * tr, base + side * tr
            zero = np.zeros_like(zt)
            pts = np.stack(
                [
                    np.hstack([lo, zero]),
                    np.hstack([hi, zero]),
                    np.hstack([hi, zt]),
                    np.hstack([lo, zt]),
                ],
                axis=1,
            )
            pc = v.to_camera(pts.reshape(-1, 3)).reshape(-1, 4, 3)
            tok = (pc[..., 2] >= v.near).all(axis=1) & (v.C[2] < trees.height[idx])
            tq = _fx(np.clip(v.project(pc), -_LIMIT, _LIMIT))
            tcols = _fog_colors(np.tile(np.array(palette.TRUNK, np.uint8), (len(idx), 1)), k)
            self.trunks = (tok.tolist(), tq, tcols.tolist())
        self.items = list(zip((dist[idx] - r).tolist(), range(len(idx))))

    def draw(self, img: np.ndarray, j: int) -> None:
        if self.trunks is not None and self.trunks[0][j]:
            cv2.fillConvexPoly(img, self.trunks[1][j], self.trunks[2][j], cv2.LINE_AA, SHIFT)
        # the rim is anti-aliased, the inner discs need not be; small crowns get fewer
        line = cv2.LINE_AA
        for (centres, radii, cols), min_r in zip(self.discs, self.MIN_RADIUS):
            if radii[j] >= min_r:
                cv2.circle(img, centres[j], radii[j], cols[j], cv2.FILLED, line, SHIFT)
            line = cv2.LINE_8


def paint_objects(img: np.ndarray, view: View, scene: Scene, dynamic: Batch | None) -> None:
    """Draw the scene's buildings, parked vehicles, trees and the dynamic vehicles into
    ``img`` (in place), far to near."""
    frames = [_BatchFrame(view, scene.batch)]
    if dynamic is not None:
        frames.append(_BatchFrame(view, dynamic))
    items: list[tuple[float, int, int]] = []
    for fi, fr in enumerate(frames):
        items.extend((d, fi, g) for d, g in fr.visible_groups())
    trees = _TreeFrame(view, scene.trees)
    items.extend((d, -1, j) for d, j in trees.items)
    items.sort(key=lambda it: -it[0])
    for _, fi, g in items:
        if fi < 0:
            trees.draw(img, g)
        else:
            frames[fi].draw_group(img, g)


def vehicle_shadow(v: Vehicle) -> list[np.ndarray]:
    """Ground polygons (world, z = 0) whose union is the cast shadow of a vehicle's box."""
    fp = v.corners()
    top = fp + palette.shadow_offset(0.8 * v.height)
    nxt = [1, 2, 3, 0]
    return [fp, top, *np.stack([fp, fp[nxt], top[nxt], top], axis=1)]


def darken_polygons(img: np.ndarray, polys_uv: list[np.ndarray], amount: float) -> None:
    """Darken ``img`` inside the union of polygons given in continuous pixel coords,
    by ``amount`` (0..1), with soft edges; works on the polygons' bounding box only."""
    polys_uv = [p for p in polys_uv if len(p) >= 3]
    if not polys_uv:
        return
    h, w = img.shape[:2]
    allp = np.concatenate(polys_uv)
    u0 = max(0, int(math.floor(allp[:, 0].min())) - 2)
    v0 = max(0, int(math.floor(allp[:, 1].min())) - 2)
    u1 = min(w, int(math.ceil(allp[:, 0].max())) + 2)
    v1 = min(h, int(math.ceil(allp[:, 1].max())) + 2)
    if u1 <= u0 or v1 <= v0:
        return
    mask = np.zeros((v1 - v0, u1 - u0), np.uint8)
    off = np.array([u0, v0], float)
    for p in polys_uv:
        cv2.fillPoly(mask, [_fx(p - off)], 255, cv2.LINE_AA, SHIFT)
    keep = 255 - cv2.multiply(mask, np.full_like(mask, int(amount * 255)), scale=1 / 255.0)
    roi = img[v0:v1, u0:u1]
    cv2.multiply(roi, cv2.merge([keep, keep, keep]), roi, scale=1 / 255.0)


class FrameMemo:
    """A camera's last clean frame and what it was drawn from. A camera that has not
    moved in an unchanged scene (a hovering drone, a stopped car) gets a copy instead of
    a redraw; sensor noise is added afterwards, so it still differs frame to frame."""

    def __init__(self):
        self._refs: tuple | None = None
        self._key: tuple | None = None
        self._img: np.ndarray | None = None

    @staticmethod
    def _make_key(pose, vehicles) -> tuple:
        return tuple(float(a) for a in pose), tuple(vehicles)

    def get(self, raster, town, vehicles, pose) -> np.ndarray | None:
        if self._refs is None or self._refs[0] is not raster or self._refs[1] is not town:
            return None
        try:
            same = self._make_key(pose, vehicles) == self._key
        except (TypeError, ValueError):  # a vehicle with array fields: no memo
            return None
        return self._img.copy() if same else None

    def put(self, raster, town, vehicles, pose, img: np.ndarray) -> None:
        self._refs = (raster, town)
        self._key = self._make_key(pose, vehicles)
        self._img = img.copy()
