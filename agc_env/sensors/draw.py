"""3D shapes of the town's objects and a painter that draws them through a pinhole.

Buildings, vehicles and their parts are *lofts*: a bottom polygon at ``z0`` joined to a
top polygon (same vertex count) at ``z1`` by quad faces. Windows, windscreens and lights
are *decals*: flat quads on a face, drawn right after it. Trees are a trunk and a
spherical crown. Both cameras are pinholes (the downward camera looks down, the forward
camera along the car), so one painter serves both: objects are sorted far to near by
the horizontal distance from the camera, back faces are culled, faces crossing the near
plane are clipped in camera coordinates.

Shapes are compiled into flat numpy arrays (:class:`Batch`) so that one frame projects
every vertex in a few vectorised operations (on rows x, y, z: numpy is slow on many
3-vectors). A frame is planned as a list of cv2 calls with painter's sort keys (object
distance, solid, face, decal), sorted once and run in one loop; only visible faces reach
cv2, a face's runs of same-coloured windows are one cv2.fillPoly call, and tree crowns
are the polygons cv2.circle would draw. Vehicles are compiled once per shape and posed
by a rotation; the scene plus the dynamic vehicles is one cached batch.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import operator
import threading
from dataclasses import dataclass, field
from typing import ClassVar

import cv2
import numpy as np

from agc_env.sensors import palette
from agc_env.sensors.raster import town_key
from agc_env.town.model import Building, Deck, Town, Vehicle

SHIFT = 4  # sub-pixel bits for cv2 drawing
_SCALE = 1 << SHIFT
_UP_LIGHT = palette.AMBIENT + palette.DIFFUSE * max(0.0, float(palette.SUN[2]))

SMALL_FACE_PX = 30.0  # faces smaller than this (px^2) are drawn without anti-aliasing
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
    face_paint: np.ndarray | None = None  # (V, 3) unlit face colours (to re-light a posed copy)
    decal_paint: np.ndarray | None = None  # (D, 3) unlit decal colours

    @property
    def n_groups(self) -> int:
        return len(self.gstart) - 1

    @functools.cached_property
    def fixed(self) -> _Fixed:
        """View-independent arrays the painter uses every frame."""
        return _Fixed(self)


class _Fixed:
    """Index maps and per-face constants of a batch (see :attr:`Batch.fixed`); point
    arrays as rows x, y, z."""

    def __init__(self, b: Batch):
        nv = len(b.bottom)
        self.nv = nv
        self.both_t = np.ascontiguousarray(np.concatenate([b.bottom, b.top]).T)
        self.ax, self.ay = b.bottom[:, 0].copy(), b.bottom[:, 1].copy()
        self.sx = b.bottom[b.nxt, 0] - self.ax
        self.sy = b.bottom[b.nxt, 1] - self.ay
        self.seg_len2 = np.maximum(self.sx * self.sx + self.sy * self.sy, 1e-12)
        self.normal_t = np.ascontiguousarray(b.normal.T)
        self.nb = (b.normal * b.bottom).sum(axis=1)
        counts = np.diff(b.start)
        self.counts = counts
        self.solid_of = np.repeat(np.arange(len(counts)), counts)
        self.group_of_solid = np.repeat(np.arange(b.n_groups), np.diff(b.gstart))
        self.group_of = self.group_of_solid[self.solid_of]
        self.vstart = b.start[b.gstart[:-1]]  # first vertex of each group
        self.sstart = b.start[:-1]
        self.top_z = b.top[np.minimum(self.sstart, max(nv - 1, 0)), 2] if nv else np.zeros(0)
        self.convex_v = b.convex[self.solid_of]
        self.vindex = np.arange(nv)
        self.sindex = np.arange(len(counts))
        self.decal_t = np.ascontiguousarray(b.decal_quad.transpose(2, 1, 0))  # (3, 4, D)

    @classmethod
    def concat(cls, parts: list[_Fixed], groups: list[int]) -> _Fixed:
        """The arrays of a concatenation of batches, from theirs (``groups``: the number
        of groups of each): the same values as computing them on the concatenation."""
        out = cls.__new__(cls)
        nvs = [f.nv for f in parts]
        voff = np.cumsum([0, *nvs[:-1]])
        soff = np.cumsum([0, *[len(f.counts) for f in parts[:-1]]])
        goff = np.cumsum([0, *groups[:-1]])
        out.nv = int(sum(nvs))
        out.both_t = np.concatenate(
            [f.both_t[:, : f.nv] for f in parts] + [f.both_t[:, f.nv :] for f in parts], axis=1
        )
        for name in ("ax", "ay", "sx", "sy", "seg_len2", "nb", "counts", "top_z", "convex_v"):
            setattr(out, name, np.concatenate([getattr(f, name) for f in parts]))
        out.normal_t = np.concatenate([f.normal_t for f in parts], axis=1)
        out.decal_t = np.concatenate([f.decal_t for f in parts], axis=2)
        for name, offs in (
            ("solid_of", soff),
            ("group_of_solid", goff),
            ("group_of", goff),
            ("vstart", voff),
            ("sstart", voff),
        ):
            setattr(out, name, np.concatenate([getattr(f, name) + o for f, o in zip(parts, offs)]))
        out.vindex = np.arange(out.nv)
        out.sindex = np.arange(len(out.counts))
        return out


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
    bottoms, tops, nxts, normals, fcols, fpaint = [], [], [], [], [], []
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
            fc = np.broadcast_to(fc if fc.ndim == 2 else fc[None], (n, 3))
            fpaint.append(fc)
            fcols.append(lit(fc, nrm))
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
        dpaint = np.array([d[2] for d in decals], float)
        dcol = lit(dpaint, np.concatenate(normals)[face_of])
    else:
        face_of = np.zeros(0, int)
        dquad = np.zeros((0, 4, 3))
        dcol = np.zeros((0, 3), np.uint8)
        dpaint = np.zeros((0, 3))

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
        face_paint=cat(fpaint, (0, 3)),
        decal_paint=dpaint,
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


@functools.lru_cache(maxsize=64)
def _shape_batch(kind: str, length: float, width: float, height: float, color: tuple) -> Batch:
    """A vehicle's compiled shape at the origin, heading +x (posed by :func:`_posed`)."""
    v = Vehicle(0.0, 0.0, 0.0, length, width, height, color, "", kind)
    return compile_parts([vehicle_parts(v)])


def _posed(local: Batch, x: float, y: float, yaw: float) -> Batch:
    """``local`` rotated by ``yaw`` and moved to ``(x, y)``, re-lit: the same arrays as
    compiling the vehicle's parts at that pose (up to rounding), much faster."""
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, s], [-s, c]])
    shift = np.array([x, y])

    def place(p: np.ndarray) -> np.ndarray:
        out = p.copy()
        out[..., :2] = p[..., :2] @ rot + shift
        return out

    normal = local.normal.copy()
    normal[:, :2] = local.normal[:, :2] @ rot
    has_decals = len(local.decal_face) > 0
    return dataclasses.replace(
        local,
        bottom=place(local.bottom),
        top=place(local.top),
        normal=normal,
        face_color=lit(local.face_paint, normal),
        decal_quad=place(local.decal_quad) if has_decals else local.decal_quad,
        decal_color=(
            lit(local.decal_paint, normal[local.decal_face]) if has_decals else local.decal_color
        ),
    )


@functools.lru_cache(maxsize=256)
def _vehicle_batch(v: Vehicle) -> Batch:
    local = _shape_batch(v.kind, v.length, v.width, v.height, tuple(v.color))
    return _posed(local, v.x, v.y, v.yaw)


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
        face_paint=None if any(b.face_paint is None for b in batches) else cat("face_paint"),
        decal_paint=None if any(b.decal_paint is None for b in batches) else cat("decal_paint"),
    )


def _concat_fixed(batches: list[Batch]) -> Batch:
    """:func:`concat_batches`, with the painter's arrays (:attr:`Batch.fixed`) joined from
    the parts' instead of recomputed."""
    out = concat_batches(batches)
    if len(batches) > 1:
        groups = [b.n_groups for b in batches]
        out.__dict__["fixed"] = _Fixed.concat([b.fixed for b in batches], groups)
    return out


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

    @functools.cached_property
    def crown_t(self) -> np.ndarray:
        """Crown centres as rows x, y, z (3, N)."""
        return np.stack([self.x, self.y, self.height - self.radius])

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
    _combos: collections.OrderedDict = field(
        default_factory=collections.OrderedDict, repr=False, compare=False
    )
    _last: frozenset = field(default=frozenset(), repr=False, compare=False)

    _cache: ClassVar[collections.OrderedDict] = collections.OrderedDict()
    _lock: ClassVar[threading.Lock] = threading.Lock()

    def with_vehicles(self, vehicles: list[Vehicle]) -> Batch:
        """One batch of the scene and ``vehicles``, cached. Consecutive frames usually
        differ by a vehicle or two (the moving UGV): the unchanged ones keep one cached
        batch with the scene and only the changed ones are appended to it. Entries are
        keyed by the vehicles' hashes (computed once) and checked for equality."""
        if not vehicles:
            return self.batch
        vs = tuple(vehicles)
        try:
            hs = tuple(map(hash, vs))
        except TypeError:  # a vehicle with an unhashable field: no caching
            return concat_batches([self.batch, *(_batch_of(v) for v in vs)])
        with self._lock:
            hit = self._combos.get(hs)
            last = self._last
        if hit is not None and hit[0] == vs:
            return hit[1]
        old = [h in last for h in hs]
        stable = tuple(v for v, o in zip(vs, old) if o)
        changed = [v for v, o in zip(vs, old) if not o]
        base = None
        if stable and changed:
            skey = tuple(h for h, o in zip(hs, old) if o)
            with self._lock:
                got = self._combos.get(skey)
            if got is not None and got[0] == stable:
                base = got[1]
            else:
                base = _concat_fixed([self.batch, *(_batch_of(v) for v in stable)])
                self._store(skey, stable, base)
        if base is not None:
            out = _concat_fixed([base, *(_batch_of(v) for v in changed)])
        else:
            out = _concat_fixed([self.batch, *(_batch_of(v) for v in vs)])
        self._store(hs, vs, out)
        self._last = frozenset(hs)
        return out

    def _store(self, key: tuple, vehicles: tuple, batch: Batch) -> None:
        with self._lock:
            self._combos[key] = (vehicles, batch)
            self._combos.move_to_end(key)
            while len(self._combos) > 8:
                self._combos.popitem(last=False)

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
        groups += [deck_parts(d) for d in town.decks]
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


def _fog_color(color, k: np.ndarray | None, n: int) -> np.ndarray:
    """One colour for ``n`` objects, blended towards the haze by factors ``k`` (n,)."""
    c = np.array(color, np.uint8)
    if k is None:
        return np.broadcast_to(c, (n, 3))
    return _fog_colors(np.broadcast_to(c, (n, 3)), k)


def _fog_colors(colors: np.ndarray, k: np.ndarray | None) -> np.ndarray:
    """Colours (N, 3) blended towards the haze by factors ``k`` (N,), as uint8."""
    if k is None:
        return colors
    haze = np.asarray(palette.HAZE, np.float32)
    c = colors.astype(np.float32)
    return np.rint(c + (haze - c) * np.clip(k, 0, 1)[:, None].astype(np.float32)).astype(np.uint8)


_LIMIT = 1e6  # clamp projected coordinates (px) so that fixed-point values fit in int32


_FCP, _FP, _PL = 0, 1, 2  # op kinds: cv2.fillConvexPoly, cv2.fillPoly, cv2.polylines
_TOP_RANK = 1 << 30  # a solid's top (and its outline) come after all its faces


class _Ops:
    """Drawing operations of one frame, in any order, with their painter's sort keys
    ``(item, solid, face, sub)``: items are groups (objects) and trees; the items are
    ordered far to near later, once all distances are known."""

    def __init__(self):
        self.kind: list[int] = []
        self.pts: list = []
        self.col: list = []
        self.arg: list = []
        self.keys: list[np.ndarray] = []

    def add(self, kind: int, pts: list, cols: list, args, keys: np.ndarray) -> None:
        n = len(pts)
        if not n:
            return
        self.kind.extend([kind] * n)
        self.pts.extend(pts)
        self.col.extend(cols)
        self.arg.extend(args if isinstance(args, list) else [args] * n)
        self.keys.append(keys.reshape(n, 4))

    def run(self, img: np.ndarray, item_rank: np.ndarray) -> None:
        if not self.kind:
            return
        k = np.concatenate(self.keys)
        order = np.lexsort((k[:, 3], k[:, 2], k[:, 1], item_rank[k[:, 0]])).tolist()
        if len(order) > 1:
            get = operator.itemgetter(*order)
        else:  # (an itemgetter of one index returns the item, not a tuple)
            i0 = order[0]

            def get(seq):
                return (seq[i0],)

        fcp, fp, pl = cv2.fillConvexPoly, cv2.fillPoly, cv2.polylines
        shift, line8 = SHIFT, cv2.LINE_8
        for k, p, c, a in zip(get(self.kind), get(self.pts), get(self.col), get(self.arg)):
            if k == 0:  # _FCP, _FP, _PL (literals: this loop runs ~1000 times a frame)
                fcp(img, p, c, a, shift)
            elif k == 1:
                fp(img, p, c, a, shift)
            else:
                pl(img, p, True, c, a, line8, shift)


def _keys(item, solid, face, sub) -> np.ndarray:
    """Sort keys (n, 4) of n operations; scalars apply to all."""
    sizes = [np.size(a) for a in (item, solid, face, sub) if np.ndim(a) > 0]
    n = sizes[0] if sizes else 1
    out = np.empty((n, 4), np.int64)
    out[:, 0], out[:, 1], out[:, 2], out[:, 3] = item, solid, face, sub
    return out


def _camera(view: View, pts_t: np.ndarray) -> np.ndarray:
    """World points as rows x, y, z (3, N) -> camera coordinates (3, N)."""
    return view.R @ (pts_t - view.C[:, None])


def _image(view: View, pc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera coordinates (3, ...) -> continuous pixel coordinates u, v (clamped)."""
    z = np.maximum(pc[2], 1e-6)
    u = np.clip(view.width / 2 + view.f * pc[0] / z, -_LIMIT, _LIMIT)
    v = np.clip(view.height / 2 + view.f * pc[1] / z, -_LIMIT, _LIMIT)
    return u, v


def _fixed_pts(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Continuous pixel coords -> cv2 fixed-point coords, shape ``u.shape + (2,)``."""
    out = np.empty((*u.shape, 2), np.int32)
    out[..., 0] = np.rint((u - 0.5) * _SCALE)
    out[..., 1] = np.rint((v - 0.5) * _SCALE)
    return out


def _plan_batch(view: View, b: Batch, ops: _Ops) -> tuple[np.ndarray, np.ndarray]:
    """Add the operations of the batch's visible objects to ``ops``; returns each
    group's distance (inf for groups out of view) and the visible groups. Arrays are
    laid out as rows (x, y, z), which numpy handles much faster than (N, 3)."""
    fx = b.fixed
    nv = fx.nv
    if nv == 0:
        return np.zeros(0), np.zeros(0, np.int64)
    C, near = view.C, view.near
    pc = _camera(view, fx.both_t)
    x, y, z = pc
    # cull: an object is out if all its corners are beyond one side of the frustum
    tx = view.width / 2 / view.f * 1.02
    ty = view.height / 2 / view.f * 1.02
    pos = z > 0
    flags = np.stack(
        [z < near, pos & (x > tx * z), pos & (x < -tx * z), pos & (y > ty * z), pos & (y < -ty * z)]
    )
    out_b = np.logical_and.reduceat(flags[:, :nv], fx.vstart, axis=1)
    out_t = np.logical_and.reduceat(flags[:, nv:], fx.vstart, axis=1)
    out = np.any(out_b & out_t, axis=0)
    # horizontal distance of the camera to each face's base segment
    ex, ey = C[0] - fx.ax, C[1] - fx.ay
    t = np.clip((ex * fx.sx + ey * fx.sy) / fx.seg_len2, 0, 1)
    dx, dy = fx.sx * t - ex, fx.sy * t - ey
    face_dist = np.sqrt(dx * dx + dy * dy)
    gdist = np.minimum.reduceat(face_dist, fx.vstart)
    keep = ~out & (gdist <= view.far)
    groups = np.flatnonzero(keep)
    gdist = np.where(keep, gdist, np.inf)
    if not len(groups):
        return gdist, groups
    vis_solid = keep[fx.group_of_solid]
    if not view.details:
        vis_solid &= ~b.detail
    vis = vis_solid[fx.solid_of]

    nx = b.nxt
    facing = C @ fx.normal_t - fx.nb > 1e-9
    cand = vis & facing
    front_v = z >= near
    front_t = front_v[nv:]
    front = front_v[:nv] & front_v[nx] & front_t & front_t[nx]
    u, v = _image(view, pc)
    ub, vb, ut, vt = u[:nv], v[:nv], u[nv:], v[nv:]
    ub1, vb1, ut1, vt1 = ub[nx], vb[nx], ut[nx], vt[nx]
    # projected face area (valid where all four corners are in front)
    area = 0.5 * np.abs(
        ub * vb1 - ub1 * vb + ub1 * vt1 - ut1 * vb1 + ut1 * vt - ut * vt1 + ut * vb - ub * vt
    )
    fog_k = view.fog(face_dist) if view.fog is not None else None
    fxy = _fixed_pts(u, v)
    fb, ft = fxy[:nv], fxy[nv:]

    # painter's order inside an object: solids by layer, then far to near; faces of a
    # non-convex solid far to near, of a convex one in order; a face's decals after it
    solid_dist = np.add.reduceat(face_dist, fx.sstart) / fx.counts
    srank = np.empty(len(solid_dist), np.int64)
    srank[np.lexsort((fx.sindex, -solid_dist, b.layer))] = fx.sindex
    face_key = fx.vindex.copy()
    nc = np.flatnonzero(cand & ~fx.convex_v)
    face_key[nc[np.argsort(-face_dist[nc], kind="stable")]] = np.arange(len(nc))

    ok = cand & (~front | (area >= view.min_face_px))
    whole = np.flatnonzero(ok & front)
    drawn = np.zeros(nv, bool)
    drawn[whole] = True
    fcol = _fog_colors(b.face_color, fog_k)
    nw = nx[whole]
    ops.add(
        _FCP,
        list(np.stack([fb[whole], fb[nw], ft[nw], ft[whole]], axis=1)),
        fcol[whole].tolist(),
        np.where(area[whole] > SMALL_FACE_PX, cv2.LINE_AA, cv2.LINE_8).tolist(),
        _keys(fx.group_of[whole], srank[fx.solid_of[whole]], face_key[whole], 0),
    )
    pcb, pct = pc[:, :nv], pc[:, nv:]
    crossing = np.flatnonzero(ok & ~front)
    if len(crossing):  # faces crossing the near plane, clipped all at once
        nxc = nx[crossing]
        qc = np.stack([pcb[:, crossing], pcb[:, nxc], pct[:, nxc], pct[:, crossing]], axis=2)
        cp, valid = _clip_quads_near(qc.transpose(1, 2, 0), near)
        cfx = _fx(np.clip(view.project(cp), -_LIMIT, _LIMIT))
        good = valid.sum(axis=1) >= 3
        crossing, cfx, valid = crossing[good], cfx[good], valid[good]
        drawn[crossing] = True
        ops.add(
            _FCP,
            [p[m] for p, m in zip(cfx, valid)],
            fcol[crossing].tolist(),
            cv2.LINE_AA,
            _keys(fx.group_of[crossing], srank[fx.solid_of[crossing]], face_key[crossing], 0),
        )
    if len(b.decal_face):
        dsel = drawn & (~front | (area >= view.min_decal_face_px))
        _plan_decals(view, b, ops, dsel, fog_k, srank, face_key)

    # tops (the camera is above them), with the roof rims
    sel = np.flatnonzero(vis_solid & b.has_top & (C[2] > fx.top_z))
    if len(sel):
        tcol = b.top_color[sel]
        if fog_k is not None:
            tcol = _fog_colors(tcol, np.minimum.reduceat(fog_k, fx.sstart)[sel])
        i0s = b.start[sel]
        i1s = b.start[sel + 1]
        tops_whole = np.logical_and.reduceat(front_t, fx.sstart)[sel]
        keys = _keys(fx.group_of_solid[sel], srank[sel], _TOP_RANK, 0)
        convex = b.convex[sel]
        for kind, m in ((_FCP, tops_whole & convex), (_FP, tops_whole & ~convex)):
            j = np.flatnonzero(m)
            if len(j):
                pts = [ft[i0:i1] for i0, i1 in zip(i0s[j].tolist(), i1s[j].tolist())]
                ops.add(
                    kind,
                    pts if kind == _FCP else [[p] for p in pts],
                    tcol[j].tolist(),
                    cv2.LINE_AA,
                    keys[j],
                )
        j = np.flatnonzero(tops_whole & b.has_outline[sel]) if view.details else []
        if len(j):
            s_out = sel[j]
            depth = np.maximum(pct[2, i0s[j]], 1e-3)
            th = np.maximum(1, np.rint(b.outline_width[s_out] * view.f / depth)).astype(int)
            ops.add(
                _PL,
                [[ft[i0:i1]] for i0, i1 in zip(i0s[j].tolist(), i1s[j].tolist())],
                b.outline[s_out].tolist(),
                th.tolist(),
                keys[j] + (0, 0, 0, 1),
            )
        pts, cols, kk = [], [], []
        some = np.logical_or.reduceat(front_t, fx.sstart)[sel]
        for j in np.flatnonzero(some & ~tops_whole).tolist():  # tops crossing the near plane
            poly = _clip_near(pct[:, i0s[j] : i1s[j]].T, near)
            if len(poly) >= 3:
                pts.append([_fx(np.clip(view.project(poly), -_LIMIT, _LIMIT))])
                cols.append(tcol[j].tolist())
                kk.append(keys[j])
        ops.add(_FP, pts, cols, cv2.LINE_AA, np.array(kk, np.int64))
    return gdist, groups


def _plan_decals(view, b, ops, sel, fog_k, srank, face_key) -> None:
    """Decals of the faces in ``sel``: runs of one colour on one face (windows of a
    storey, a column) are one cv2.fillPoly call."""
    fx = b.fixed
    dsel = np.flatnonzero(sel[b.decal_face])
    if not len(dsel):
        return
    n = len(dsel)
    pc = _camera(view, fx.decal_t[:, :, dsel].reshape(3, -1)).reshape(3, 4, n)
    inside = pc[2] >= view.near  # (4, n)
    whole = inside.all(axis=0)
    keep = np.flatnonzero(whole | inside.any(axis=0))
    if not len(keep):
        return
    if len(keep) < n:
        dsel, pc, whole = dsel[keep], pc[:, :, keep], whole[keep]
    u, v = _image(view, pc)  # (4, n) each
    # decals that would cover only a few pixels, or less than a pixel across, are noise
    u1, v1 = u[[1, 2, 3, 0]], v[[1, 2, 3, 0]]
    area = 0.5 * np.abs((u * v1 - u1 * v).sum(axis=0))
    longest = np.sqrt(((u1 - u) ** 2 + (v1 - v) ** 2).max(axis=0))
    big = np.flatnonzero(~whole | ((area >= view.min_decal_px) & (area >= longest)))
    if not len(big):
        return
    dsel, whole = dsel[big], whole[big]
    fpts = _fixed_pts(u[:, big].T, v[:, big].T)  # (n, 4, 2)
    pts: list = list(fpts)
    cross = np.flatnonzero(~whole)
    if len(cross):  # decals crossing the near plane, clipped all at once
        qc = pc[:, :, big[cross]].transpose(2, 1, 0)
        cp, valid = _clip_quads_near(qc, view.near)
        cfx = _fx(np.clip(view.project(cp), -_LIMIT, _LIMIT))
        for j, k in enumerate(cross.tolist()):
            pts[k] = cfx[j][valid[j]]
    faces = b.decal_face[dsel]
    cols = _fog_colors(b.decal_color[dsel], fog_k[faces] if fog_k is not None else None)
    change = (faces[1:] != faces[:-1]) | np.any(cols[1:] != cols[:-1], axis=1)
    starts = np.concatenate([[0], np.flatnonzero(change) + 1])
    ends = np.append(starts[1:], len(faces))
    rf = faces[starts]
    sub = 1 + np.arange(len(starts)) - np.searchsorted(rf, rf)
    keys = _keys(fx.group_of[rf], srank[fx.solid_of[rf]], face_key[rf], sub)
    single = (ends - starts) == 1
    rcols = cols[starts].tolist()
    s_list, e_list = starts.tolist(), ends.tolist()
    one = np.flatnonzero(single).tolist()
    many = np.flatnonzero(~single).tolist()
    ops.add(_FCP, [pts[s_list[r]] for r in one], [rcols[r] for r in one], cv2.LINE_AA, keys[one])
    ops.add(
        _FP,
        [pts[s_list[r] : e_list[r]] for r in many],
        [rcols[r] for r in many],
        cv2.LINE_8,
        keys[many],
    )


_RINGS = (
    (palette.TREE_DARK, 1.0, 0.0),
    (palette.TREE_CROWN, 0.82, 0.14),
    (palette.TREE_LIGHT, 0.42, 0.4),
)
_RING_MIN = (_SCALE // 2, 2 * _SCALE, 2 * _SCALE)  # per ring, fixed-point px


@functools.lru_cache(maxsize=8)
def _unit_circle(step_deg: int) -> tuple[np.ndarray, np.ndarray]:
    """cos, sin (K,) of the vertices of the polygon cv2 uses for a circle, every
    ``step_deg`` degrees (from its float sine table)."""
    a = np.radians(np.arange(0, 360, step_deg))
    return np.cos(a).astype(np.float32).astype(float), np.sin(a).astype(np.float32).astype(float)


_DISC_STEP = np.select(
    [np.arange(41) < 3, np.arange(41) < 10, np.arange(41) < 15, np.arange(41) < 40],
    [90, 30, 18, 10],
    5,
)  # degrees between a disc's vertices, by radius in whole pixels


def _add_discs(ops: _Ops, cu, cv, radii, cols, line: int, keys: np.ndarray) -> None:
    """Filled discs as convex polygons, like cv2.circle draws them (a polygon with a
    vertex every 90, 30 or 18 degrees below 3, 10 or 15 px radius) but with a vertex
    every 10 degrees up to 40 px (5 above, as cv2), which looks the same and is cheaper.
    Centres ``cu, cv`` and ``radii`` in fixed point."""
    step = _DISC_STEP[np.minimum((radii + _SCALE // 2) >> SHIFT, len(_DISC_STEP) - 1)]
    steps = np.unique(step).tolist()
    for d in steps:
        cos, sin = _unit_circle(d)
        if len(steps) == 1:
            cu_, cv_, r_, c_, k_ = cu, cv, radii, cols, keys
        else:
            idx = np.flatnonzero(step == d)
            cu_, cv_, r_, c_, k_ = cu[idx], cv[idx], radii[idx], cols[idx], keys[idx]
        poly = np.empty((len(r_), len(cos), 2), np.int32)
        rr = r_[:, None].astype(float)
        poly[..., 0] = np.rint(cu_[:, None] + rr * cos)
        poly[..., 1] = np.rint(cv_[:, None] + rr * sin)
        ops.add(_FCP, list(poly), c_.tolist(), line, k_)


def _plan_trees(view: View, trees: Trees, ops: _Ops, item0: int) -> np.ndarray:
    """Add the trees' crowns (three shaded discs) and trunks; returns the distance of
    each tree in view, whose item ids are ``item0 + i``."""
    if len(trees.x) == 0:
        return np.zeros(0)
    v = view
    r = trees.radius
    crown = trees.crown_t
    cc = _camera(v, crown)
    dx, dy = trees.x - v.C[0], trees.y - v.C[1]
    dist = np.sqrt(dx * dx + dy * dy)
    tx = v.width / 2 / v.f
    ty = v.height / 2 / v.f
    z = cc[2]
    ok = z > v.near + 0.5 * r
    ok &= np.abs(cc[0]) - r < tx * z + r
    ok &= cc[1] - r < ty * z + r
    ok &= -cc[1] - r < ty * z + (trees.height if v.trunks else r)
    ok &= dist - r <= v.far
    idx = np.flatnonzero(ok)
    n = len(idx)
    if not n:
        return np.zeros(0)
    cc, r = cc[:, idx], r[idx]
    u, w = _image(v, cc)
    rad = v.f * r / cc[2]
    # the lit side of a crown faces the sun: its direction in the image
    su, sw = _image(v, _camera(v, crown[:, idx] + palette.SUN[:, None] * (0.5 * r)))
    du, dw = su - u, sw - w
    norm = np.maximum(np.sqrt(du * du + dw * dw), 1e-9)
    du /= norm
    dw /= norm
    k = v.fog(dist[idx]) if v.fog is not None else None
    items = item0 + np.arange(n)
    for ring, ((col, fr, off), min_r) in enumerate(zip(_RINGS, _RING_MIN)):
        o = off * rad
        cu = np.rint((np.clip(u + du * o, -_LIMIT, _LIMIT) - 0.5) * _SCALE).astype(np.int64)
        cv = np.rint((np.clip(w + dw * o, -_LIMIT, _LIMIT) - 0.5) * _SCALE).astype(np.int64)
        rr = np.rint(rad * fr * _SCALE).astype(np.int64)
        big = np.flatnonzero(rr >= min_r)
        cols = _fog_color(col, k, n)[big]
        line = cv2.LINE_AA if ring == 0 else cv2.LINE_8
        keys = _keys(items[big], 0, 0, ring + 1)
        _add_discs(ops, cu[big], cv[big], rr[big], cols, line, keys)
    if v.trunks:
        side = v.R[0, :2] / max(np.linalg.norm(v.R[0, :2]), 1e-9)
        base = np.column_stack([trees.x[idx], trees.y[idx]])
        tr = trees.trunk[idx][:, None]
        zt = (trees.height[idx] - r)[:, None]
        lo, hi = base - side * tr, base + side * tr
        zero = np.zeros_like(zt)
        corners = [np.hstack([lo, zero]), np.hstack([hi, zero]), np.hstack([hi, zt])]
        pts = np.stack([*corners, np.hstack([lo, zt])], axis=1)
        pc = v.to_camera(pts.reshape(-1, 3)).reshape(-1, 4, 3)
        tok = np.flatnonzero((pc[..., 2] >= v.near).all(axis=1) & (v.C[2] < trees.height[idx]))
        tq = _fx(np.clip(v.project(pc[tok]), -_LIMIT, _LIMIT))
        tcols = _fog_color(palette.TRUNK, k, n)[tok].tolist()
        ops.add(_FCP, list(tq), tcols, cv2.LINE_AA, _keys(items[tok], 0, 0, 0))
    return dist[idx] - r


def paint_batch(img: np.ndarray, view: View, batch: Batch, trees: Trees) -> None:
    """Draw a batch's objects and the trees into ``img`` (in place), far to near."""
    ops = _Ops()
    gdist, groups = _plan_batch(view, batch, ops)
    tdist = _plan_trees(view, trees, ops, len(gdist))
    if not ops.kind:
        return
    # items far to near; ties keep the order objects, then trees
    d = np.concatenate([gdist, tdist])
    rank = np.empty(len(d), np.int64)
    rank[np.argsort(-d, kind="stable")] = np.arange(len(d))
    ops.run(img, rank)


def paint_objects(img: np.ndarray, view: View, scene: Scene, dynamic: Batch | None) -> None:
    """Draw the scene's buildings, parked vehicles, trees and the dynamic vehicles into
    ``img`` (in place), far to near."""
    batch = scene.batch if dynamic is None else concat_batches([scene.batch, dynamic])
    paint_batch(img, view, batch, scene.trees)


def paint_scene(img: np.ndarray, view: View, scene: Scene, vehicles: list[Vehicle]) -> None:
    """:func:`paint_objects` for a list of vehicles, with the combined batch cached."""
    paint_batch(img, view, scene.with_vehicles(vehicles), scene.trees)


def vehicle_shadow(v: Vehicle) -> list[np.ndarray]:
    """Ground polygons (world, z = 0) whose union is the cast shadow of a vehicle's box."""
    fp = v.corners()
    top = fp + palette.shadow_offset(0.8 * v.height)
    nxt = [1, 2, 3, 0]
    return [fp, top, *np.stack([fp, fp[nxt], top[nxt], top], axis=1)]


def _convex_hull(pts: np.ndarray) -> np.ndarray:
    """Convex hull (CCW) of a few 2D points (Andrew's monotone chain)."""
    p = sorted(map(tuple, pts.tolist()))

    def half(seq):
        out: list = []
        for q in seq:
            while (
                len(out) >= 2
                and (
                    (out[-1][0] - out[-2][0]) * (q[1] - out[-2][1])
                    - (out[-1][1] - out[-2][1]) * (q[0] - out[-2][0])
                )
                <= 0
            ):
                out.pop()
            out.append(q)
        return out[:-1]

    return np.array(half(p) + half(p[::-1]), float)


@functools.lru_cache(maxsize=256)
def _shadow_hull(v: Vehicle) -> np.ndarray:
    return _convex_hull(np.concatenate(vehicle_shadow(v)[:2]))


def shadow_outline(v: Vehicle) -> np.ndarray:
    """The cast shadow of a vehicle's box as one convex ground polygon (world, z = 0):
    the union of :func:`vehicle_shadow` (a box swept along the sun is convex)."""
    try:
        return _shadow_hull(v)
    except TypeError:  # an unhashable field
        return _convex_hull(np.concatenate(vehicle_shadow(v)[:2]))


@functools.lru_cache(maxsize=8)
def _keep_lut(amount: float) -> np.ndarray:
    m = np.arange(256, dtype=np.uint8)
    return (255 - cv2.multiply(m, np.full_like(m, int(amount * 255)), scale=1 / 255.0)).ravel()


def darken_convex(img: np.ndarray, poly_uv: np.ndarray, amount: float) -> None:
    """Darken ``img`` inside one convex polygon (continuous pixel coords) by ``amount``
    (0..1), with soft edges: :func:`darken_polygons` for a single convex polygon."""
    h, w = img.shape[:2]
    u0 = max(0, int(math.floor(poly_uv[:, 0].min())) - 2)
    v0 = max(0, int(math.floor(poly_uv[:, 1].min())) - 2)
    u1 = min(w, int(math.ceil(poly_uv[:, 0].max())) + 2)
    v1 = min(h, int(math.ceil(poly_uv[:, 1].max())) + 2)
    if u1 <= u0 or v1 <= v0:
        return
    mask = np.zeros((v1 - v0, u1 - u0), np.uint8)
    cv2.fillConvexPoly(mask, _fx(poly_uv - (u0, v0)), 255, cv2.LINE_AA, SHIFT)
    keep = cv2.LUT(mask, _keep_lut(amount))
    roi = img[v0:v1, u0:u1]
    cv2.multiply(roi, cv2.merge([keep, keep, keep]), roi, scale=1 / 255.0)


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
    keep = cv2.LUT(mask, _keep_lut(amount))
    roi = img[v0:v1, u0:u1]
    cv2.multiply(roi, cv2.merge([keep, keep, keep]), roi, scale=1 / 255.0)


class FrameMemo:
    """A camera's last clean frame and what it was drawn from. A camera that has not
    moved in an unchanged scene (a hovering drone, a stopped car) gets a copy instead of
    a redraw; sensor noise is added afterwards, so it still differs frame to frame.

    The frame is kept (copied) only once a view repeats: a moving camera, which never
    hits the memo, then pays no copy per frame, and a still one one redraw."""

    def __init__(self):
        self._refs: tuple | None = None
        self._key: tuple | None = None
        self._img: np.ndarray | None = None

    @staticmethod
    def _make_key(pose, vehicles) -> tuple:
        return tuple(float(a) for a in pose), tuple(vehicles)

    def _same(self, raster, town, vehicles, pose) -> bool:
        if self._refs is None or self._refs[0] is not raster or self._refs[1] is not town:
            return False
        try:
            return self._make_key(pose, vehicles) == self._key
        except (TypeError, ValueError):  # a vehicle with array fields: no memo
            return False

    def get(self, raster, town, vehicles, pose) -> np.ndarray | None:
        if self._img is None or not self._same(raster, town, vehicles, pose):
            return None
        return self._img.copy()

    def put(self, raster, town, vehicles, pose, img: np.ndarray) -> None:
        repeat = self._same(raster, town, vehicles, pose)
        self._refs = (raster, town)
        self._key = self._make_key(pose, vehicles)
        self._img = img.copy() if repeat else None
