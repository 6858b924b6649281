"""Compiled geometry: shapes flattened into numpy arrays for the painter.

:func:`compile_parts` turns objects (lists of :class:`~agc_env.sensors.models.Part`)
into a :class:`Batch`, flat arrays so that one frame projects every vertex in a few
vectorised operations. Vehicles are compiled once per shape and posed by a rotation;
:class:`Scene` holds a town's compiled buildings and parked vehicles and caches the
scene joined with the dynamic vehicles of recent frames.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import io
import math
import threading
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import cv2
import numpy as np

from agc_env import cache
from agc_env.memo import SharedCache
from agc_env.sensors.content import code_fingerprint, town_key
from agc_env.sensors.lighting import DEFAULT, Lighting
from agc_env.sensors.models import Part, Trees, building_parts, deck_parts, vehicle_parts
from agc_env.town.model import Town, Vehicle


def _ranges(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """``concatenate([arange(s, e) for s, e in zip(starts, ends)])``, vectorised."""
    sizes = np.maximum(np.asarray(ends) - np.asarray(starts), 0)
    total = int(sizes.sum())
    if not total:
        return np.zeros(0, np.int64)
    offsets = np.repeat(np.asarray(starts) - (np.cumsum(sizes) - sizes), sizes)
    return (offsets + np.arange(total)).astype(np.int64)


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
    underside: np.ndarray  # (S,) bool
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

    def select(self, groups: np.ndarray) -> Batch:
        """The objects ``groups`` (ascending group indices) as a batch of their own."""
        groups = np.asarray(groups, np.int64)
        solids = _ranges(self.gstart[groups], self.gstart[groups + 1])
        vs, ve = self.start[solids], self.start[solids + 1]
        verts = _ranges(vs, ve)
        remap = np.full(len(self.bottom), -1, np.int64)
        remap[verts] = np.arange(len(verts))
        dec = remap[self.decal_face]
        keep = np.flatnonzero(dec >= 0)

        def cum(sizes):
            return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

        return Batch(
            bottom=self.bottom[verts],
            top=self.top[verts],
            nxt=remap[self.nxt[verts]],
            normal=self.normal[verts],
            face_color=self.face_color[verts],
            start=cum(ve - vs),
            top_color=self.top_color[solids],
            has_top=self.has_top[solids],
            outline=self.outline[solids],
            has_outline=self.has_outline[solids],
            outline_width=self.outline_width[solids],
            detail=self.detail[solids],
            underside=self.underside[solids],
            layer=self.layer[solids],
            convex=self.convex[solids],
            gstart=cum(self.gstart[groups + 1] - self.gstart[groups]),
            decal_quad=self.decal_quad[keep],
            decal_color=self.decal_color[keep],
            decal_face=dec[keep],
            face_paint=None if self.face_paint is None else self.face_paint[verts],
            decal_paint=None if self.decal_paint is None else self.decal_paint[keep],
        )

    def group_boxes(self) -> np.ndarray:
        """``(x0, y0, x1, y1)`` (G, 4) of each object's ground plan."""
        if not len(self.bottom):
            return np.zeros((0, 4))
        vstart = self.start[self.gstart[:-1]]
        xy = np.concatenate([self.bottom[:, :2], self.top[:, :2]], axis=1)
        lo = np.minimum.reduceat(np.minimum(xy[:, :2], xy[:, 2:]), vstart)
        hi = np.maximum.reduceat(np.maximum(xy[:, :2], xy[:, 2:]), vstart)
        return np.column_stack([lo, hi])

    def relit(self, lighting: Lighting) -> Batch:
        """The same objects lit by ``lighting`` (the view-independent painter arrays are
        shared)."""
        out = dataclasses.replace(
            self,
            face_color=lighting.lit(self.face_paint, self.normal),
            decal_color=lighting.lit(self.decal_paint, self.normal[self.decal_face])
            if len(self.decal_face)
            else self.decal_color,
        )
        out.__dict__["fixed"] = self.fixed
        return out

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
        box = b.group_boxes()
        self.extent = np.hypot(box[:, 2] - box[:, 0], box[:, 3] - box[:, 1])  # (G,) metres
        self.convex_v = b.convex[self.solid_of]
        self.vindex = np.arange(nv)
        self.sindex = np.arange(len(counts))
        self.decal_t = np.ascontiguousarray(b.decal_quad.transpose(2, 1, 0))  # (3, 4, D)
        # (V,) the largest decal on each face (m^2; 0: none), which bounds its image size
        self.decal_area = np.zeros(nv)
        if len(b.decal_face):
            (ax, ay, az), (bx, by, bz) = (
                (self.decal_t[:, 2] - self.decal_t[:, 0]),
                (self.decal_t[:, 3] - self.decal_t[:, 1]),
            )
            cross = (ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx)
            area = 0.5 * np.sqrt(cross[0] ** 2 + cross[1] ** 2 + cross[2] ** 2)
            starts = np.flatnonzero(np.diff(b.decal_face, prepend=-1))  # (sorted by face)
            self.decal_area[b.decal_face[starts]] = np.maximum.reduceat(area, starts)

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
        names = ("ax", "ay", "sx", "sy", "seg_len2", "nb", "counts", "top_z", "convex_v", "extent")
        names += ("decal_area",)
        for name in names:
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


def compile_parts(groups: list[list[Part]], lighting: Lighting = DEFAULT) -> Batch:
    """Flatten objects (each a list of parts) into a :class:`Batch` lit by ``lighting``."""
    bottoms, tops, nxts, normals, fcols, fpaint = [], [], [], [], [], []
    start, top_c, has_top, outl, has_outl, detail, layer, convex = [0], [], [], [], [], [], [], []
    underside = []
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
            fcols.append(lighting.lit(fc, nrm))
            top_c.append(p.top_color if p.top_color is not None else (0, 0, 0))
            has_top.append(p.top_color is not None)
            outl.append(p.outline if p.outline is not None else (0, 0, 0))
            has_outl.append(p.outline is not None)
            outl_w.append(p.outline_width)
            detail.append(p.detail)
            underside.append(p.underside)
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
        dcol = lighting.lit(dpaint, np.concatenate(normals)[face_of])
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
        underside=np.array(underside, bool),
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


@functools.lru_cache(maxsize=256)  # room for the traffic's shapes (agc_env.traffic)
def _shape_batch(kind: str, length: float, width: float, height: float, color: tuple) -> Batch:
    """A vehicle's compiled shape at the origin, heading +x (posed by :func:`_posed`)."""
    v = Vehicle(0.0, 0.0, 0.0, length, width, height, color, "", kind)
    return compile_parts([vehicle_parts(v)])


def _posed(local: Batch, x: float, y: float, yaw: float, lighting: Lighting = DEFAULT) -> Batch:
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
        face_color=lighting.lit(local.face_paint, normal),
        decal_quad=place(local.decal_quad) if has_decals else local.decal_quad,
        decal_color=(
            lighting.lit(local.decal_paint, normal[local.decal_face])
            if has_decals
            else local.decal_color
        ),
    )


@functools.lru_cache(maxsize=512)
def _vehicle_batch(v: Vehicle, lighting: Lighting = DEFAULT) -> Batch:
    local = _shape_batch(v.kind, v.length, v.width, v.height, tuple(v.color))
    return _posed(local, v.x, v.y, v.yaw, lighting)


def concat_batches(batches: list[Batch]) -> Batch:
    """One batch holding the objects of several."""
    if len(batches) == 1:
        return batches[0]
    voff = np.cumsum([0] + [len(b.bottom) for b in batches[:-1]])
    soff = np.cumsum([0] + [len(b.start) - 1 for b in batches[:-1]])

    def cat(name):
        return np.concatenate([getattr(b, name) for b in batches])

    def offsets(name, shifts):
        parts = [getattr(b, name)[1:] + o for b, o in zip(batches, shifts)]
        return np.concatenate([[0], *parts]).astype(np.int64)

    return Batch(
        bottom=cat("bottom"),
        top=cat("top"),
        nxt=np.concatenate([b.nxt + o for b, o in zip(batches, voff)]),
        normal=cat("normal"),
        face_color=cat("face_color"),
        start=offsets("start", voff),
        top_color=cat("top_color"),
        has_top=cat("has_top"),
        outline=cat("outline"),
        has_outline=cat("has_outline"),
        outline_width=cat("outline_width"),
        detail=cat("detail"),
        underside=cat("underside"),
        layer=cat("layer"),
        convex=cat("convex"),
        gstart=offsets("gstart", soff),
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


MOVER_IDS = ("traffic-", "pedestrian-", "parked-")
"""Id prefixes of the vehicles that :mod:`agc_env.traffic` moves: dozens change pose every
frame, so they are posed together (:func:`movers_batch`) instead of one by one through
the posed-vehicle cache; every other vehicle keeps that path and its exact arrays."""


@dataclass(frozen=True)
class _PackedShape:
    """A compiled shape's arrays as :func:`movers_batch` joins them: the per-vertex
    floats side by side (bottom, top, normal, face paint), so that joining dozens of
    shapes is a few concatenations instead of one per field and shape."""

    vertices: np.ndarray  # (V, 12) float: bottom, top, normal, face paint
    nxt: np.ndarray  # (V,) int64
    counts: np.ndarray  # (S,) int64: vertices per solid
    colors: np.ndarray  # (S, 6) uint8: top colour, outline
    flags: np.ndarray  # (S, 5) bool: has_top, has_outline, detail, underside, convex
    outline_width: np.ndarray  # (S,) float
    layer: np.ndarray  # (S,) int64
    decal_quad: np.ndarray  # (D, 4, 3)
    decal_paint: np.ndarray  # (D, 3) float
    decal_face: np.ndarray  # (D,) int64


@functools.lru_cache(maxsize=256)  # as _shape_batch's
def _packed_shape(kind: str, length: float, width: float, height: float, color: tuple):
    b = _shape_batch(kind, length, width, height, color)
    return _PackedShape(
        vertices=np.concatenate([b.bottom, b.top, b.normal, b.face_paint], axis=1),
        nxt=b.nxt,
        counts=np.diff(b.start),
        colors=np.concatenate([b.top_color, b.outline], axis=1),
        flags=np.column_stack([b.has_top, b.has_outline, b.detail, b.underside, b.convex]),
        outline_width=b.outline_width,
        layer=b.layer,
        decal_quad=b.decal_quad,
        decal_paint=b.decal_paint,
        decal_face=b.decal_face,
    )


def movers_batch(vehicles: Sequence[Vehicle], lighting: Lighting = DEFAULT) -> Batch:
    """The vehicles as one batch, each shape (compiled once per shape) turned and moved
    to its pose in one vectorised pass, lit once: the arrays :func:`_posed` gives each,
    up to rounding (and exactly those of posing :func:`concat_batches` of the shapes)."""
    packs = [_packed_shape(v.kind, v.length, v.width, v.height, tuple(v.color)) for v in vehicles]
    nv = [len(k.nxt) for k in packs]
    voff = np.cumsum([0, *nv[:-1]])
    counts = np.concatenate([k.counts for k in packs])
    solids = np.array([len(k.counts) for k in packs])
    vert = np.concatenate([k.vertices for k in packs])
    colors = np.concatenate([k.colors for k in packs])
    flags = np.concatenate([k.flags for k in packs])
    decal_face = np.concatenate([k.decal_face + o for k, o in zip(packs, voff)])
    decal_quad = np.concatenate([k.decal_quad for k in packs])
    pose = np.array([(v.x, v.y, v.yaw) for v in vehicles], float).reshape(-1, 3)
    group_of = np.repeat(np.arange(len(vehicles)), solids)  # per solid
    vgroup = np.repeat(group_of, counts)  # per vertex
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])

    def place(p: np.ndarray, g: np.ndarray, shift: bool = True) -> np.ndarray:
        """Points ``p`` (N, 3), or decal quads (N, 4, 3), of groups ``g`` (N,) posed."""
        k = (slice(None),) + (None,) * (p.ndim - 2)  # one pose per row
        cg, sg = c[g][k], s[g][k]
        x, y = (pose[g, 0][k], pose[g, 1][k]) if shift else (0.0, 0.0)
        out = p.copy()
        out[..., 0] = p[..., 0] * cg - p[..., 1] * sg + x
        out[..., 1] = p[..., 0] * sg + p[..., 1] * cg + y
        return out

    normal = place(vert[:, 6:9], vgroup, shift=False)
    face_paint = np.ascontiguousarray(vert[:, 9:12])
    decal_paint = np.concatenate([k.decal_paint for k in packs])
    has_decals = len(decal_face) > 0
    dgroup = vgroup[decal_face]
    return Batch(
        bottom=place(vert[:, 0:3], vgroup),
        top=place(vert[:, 3:6], vgroup),
        nxt=np.concatenate([k.nxt + o for k, o in zip(packs, voff)]),
        normal=normal,
        face_color=lighting.lit(face_paint, normal),
        start=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
        top_color=np.ascontiguousarray(colors[:, :3]),
        has_top=flags[:, 0].copy(),
        outline=np.ascontiguousarray(colors[:, 3:]),
        has_outline=flags[:, 1].copy(),
        outline_width=np.concatenate([k.outline_width for k in packs]),
        detail=flags[:, 2].copy(),
        underside=flags[:, 3].copy(),
        layer=np.concatenate([k.layer for k in packs]),
        convex=flags[:, 4].copy(),
        gstart=np.concatenate([[0], np.cumsum(solids)]).astype(np.int64),
        decal_quad=place(decal_quad, dgroup) if has_decals else decal_quad,
        decal_color=(
            lighting.lit(decal_paint, normal[decal_face])
            if has_decals
            else np.zeros((0, 3), np.uint8)
        ),
        decal_face=decal_face,
        face_paint=face_paint,
        decal_paint=decal_paint,
    )


def is_mover(v: Vehicle) -> bool:
    """Whether ``v`` is one of the vehicles :mod:`agc_env.traffic` moves (:data:`MOVER_IDS`)."""
    return isinstance(v.id, str) and v.id.startswith(MOVER_IDS)


def _batches_of(vehicles: Sequence[Vehicle], lighting: Lighting = DEFAULT) -> list[Batch]:
    """Batches of ``vehicles``: one each (cached by pose), the traffic's together at the
    end (:data:`MOVER_IDS`)."""
    movers = [v for v in vehicles if is_mover(v)]
    if not movers:
        return [_batch_of(v, lighting) for v in vehicles]
    out = [_batch_of(v, lighting) for v in vehicles if not is_mover(v)]
    return [*out, movers_batch(movers, lighting)]


def _batch_of(v: Vehicle, lighting: Lighting = DEFAULT) -> Batch:
    try:
        return _vehicle_batch(v, lighting)
    except TypeError:  # an unhashable field (a list or array colour): no caching
        return compile_parts([vehicle_parts(v)], lighting)


def vehicles_batch(vehicles, lighting: Lighting = DEFAULT) -> Batch | None:
    """A batch of the given vehicles (compiled shapes are cached per vehicle)."""
    vs = list(vehicles)
    if not vs:
        return None
    return concat_batches(_batches_of(vs, lighting))


CELL = 32.0  # metres: side of the spatial index's cells
SUBSETS = 12  # visible subsets kept per scene (a few per camera)


def _cell_lists(boxes: np.ndarray, x0: float, y0: float, nx: int, ny: int) -> tuple:
    """CSR lists of the items whose box ``(x0, y0, x1, y1)`` meets each grid cell:
    ``(offsets (nx*ny + 1,), items)``."""
    cells: list[np.ndarray] = []
    items: list[np.ndarray] = []
    for k, (a, b, c, d) in enumerate(boxes.tolist()):
        i0, i1 = max(0, int((a - x0) // CELL)), min(nx - 1, int((c - x0) // CELL))
        j0, j1 = max(0, int((b - y0) // CELL)), min(ny - 1, int((d - y0) // CELL))
        if i1 < i0 or j1 < j0:
            continue
        ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1))
        cells.append((jj * nx + ii).ravel())
        items.append(np.full(ii.size, k))
    if not cells:
        return np.zeros(nx * ny + 1, np.int64), np.zeros(0, np.int64)
    c, it = np.concatenate(cells), np.concatenate(items)
    order = np.argsort(c, kind="stable")
    counts = np.bincount(c, minlength=nx * ny)
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64), it[order]


class _Grid:
    """Objects and trees by the :data:`CELL` cells of a grid over the town, so that a
    view projects only what stands in its region of the ground."""

    def __init__(self, group_boxes: np.ndarray, trees: Trees):
        tree_boxes = np.column_stack(
            [trees.x - trees.radius, trees.y - trees.radius, trees.x + trees.radius]
            + [trees.y + trees.radius]
        ).reshape(-1, 4)
        boxes = np.concatenate([group_boxes, tree_boxes])
        lo = boxes[:, :2].min(axis=0) if len(boxes) else np.zeros(2)
        hi = boxes[:, 2:].max(axis=0) if len(boxes) else np.zeros(2)
        self.x0, self.y0 = float(lo[0]) - CELL, float(lo[1]) - CELL
        self.nx = int((hi[0] - self.x0) // CELL) + 2
        self.ny = int((hi[1] - self.y0) // CELL) + 2
        self.n_groups, self.n_trees = len(group_boxes), len(tree_boxes)
        self.groups = _cell_lists(group_boxes, self.x0, self.y0, self.nx, self.ny)
        self.trees = _cell_lists(tree_boxes, self.x0, self.y0, self.nx, self.ny)
        self._kernel = np.ones((3, 3), np.uint8)

    def cells(self, region: np.ndarray, margin: int = 1) -> np.ndarray:
        """Mask (ny, nx) of the cells a convex ground polygon ``region`` (N, 2) meets,
        grown by ``margin`` cells."""
        mask = np.zeros((self.ny, self.nx), np.uint8)
        pts = (np.asarray(region, float) - (self.x0, self.y0)) / CELL - 0.5
        pts = np.rint(np.clip(pts, -1e5, 1e5) * 16).astype(np.int32)
        cv2.fillConvexPoly(mask, pts, 1, cv2.LINE_8, 4)
        return cv2.dilate(mask, self._kernel, iterations=margin).astype(bool)

    def bounds(self, mask: np.ndarray) -> tuple[float, float, float, float]:
        """World box ``(x0, y0, x1, y1)`` of the cells in ``mask``."""
        rows, cols = np.nonzero(mask)
        if not len(rows):
            return (0.0, 0.0, -1.0, -1.0)
        x0, y0 = self.x0 + cols.min() * CELL, self.y0 + rows.min() * CELL
        return (x0, y0, self.x0 + (cols.max() + 1) * CELL, self.y0 + (rows.max() + 1) * CELL)

    def query(self, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ascending indices of the objects and of the trees in the cells of ``mask``."""
        cells = np.flatnonzero(mask)
        out = []
        for (offsets, items), n in ((self.groups, self.n_groups), (self.trees, self.n_trees)):
            seen = np.zeros(n, bool)
            seen[items[_ranges(offsets[cells], offsets[cells + 1])]] = True
            out.append(np.flatnonzero(seen))
        return out[0], out[1]


@dataclass
class Scene:
    """The static 3D content of a town (buildings and parked vehicles, trees), lit, with
    a spatial index; it hands a view the objects in its region joined with the dynamic
    vehicles there (:meth:`visible`), cached across frames."""

    batch: Batch
    trees: Trees
    lighting: Lighting = DEFAULT
    parked: frozenset = frozenset()
    _subsets: collections.OrderedDict = field(
        default_factory=collections.OrderedDict, repr=False, compare=False
    )
    _combos: collections.OrderedDict = field(
        default_factory=collections.OrderedDict, repr=False, compare=False
    )
    _last: frozenset = field(default=frozenset(), repr=False, compare=False)

    # a town's scenes while a camera holds them, and its last two (the fixed look's, on
    # which every other lighting's is built, and the latest lighting's)
    _cache: ClassVar[SharedCache[Scene]] = SharedCache(2)
    _lock: ClassVar[threading.Lock] = threading.Lock()

    @functools.cached_property
    def grid(self) -> _Grid:
        return _Grid(self.batch.group_boxes(), self.trees)

    def visible(self, region: np.ndarray, vehicles) -> tuple[Batch, Trees]:
        """The objects and trees standing in (at least) the cells that the convex ground
        polygon ``region`` meets, with the ``vehicles`` there (the town's parked
        vehicles among them are drawn from the scene already and skipped). A subset is
        built a cell wider than asked and reused while later regions stay inside it, so
        a moving camera rebuilds it only every few dozen metres."""
        need = self.grid.cells(region)
        hit = None
        with self._lock:
            for key in reversed(self._subsets):
                if not (need & ~self._subsets[key][0]).any():
                    hit = key
                    break
            if hit is not None:
                self._subsets.move_to_end(hit)
                mask, box, base, trees = self._subsets[hit]
        if hit is None:
            mask = self.grid.cells(region, margin=2)
            groups, tree_ids = self.grid.query(mask)
            box = self.grid.bounds(mask)
            base, trees = self.batch.select(groups), self.trees.select(tree_ids)
            hit = mask.tobytes()
            with self._lock:
                self._subsets[hit] = (mask, box, base, trees)
                while len(self._subsets) > SUBSETS:
                    self._subsets.popitem(last=False)
        x0, y0, x1, y1 = box
        vs = [v for v in vehicles if x0 <= v.x <= x1 and y0 <= v.y <= y1 and not self.is_parked(v)]
        return self._with_vehicles(hit, base, vs), trees

    def is_parked(self, v: Vehicle) -> bool:
        """Whether ``v`` is one of the town's parked vehicles (drawn from the scene)."""
        if is_mover(v):  # the traffic's never are (and hashing dozens a frame costs)
            return False
        try:
            return v in self.parked
        except TypeError:  # an unhashable field: not one of the town's
            return False

    def with_vehicles(self, vehicles: list[Vehicle]) -> Batch:
        """One batch of the whole scene and ``vehicles``, cached (see :meth:`visible`)."""
        return self._with_vehicles(b"all", self.batch, list(vehicles))

    def _with_vehicles(self, key: bytes, base: Batch, vehicles: list[Vehicle]) -> Batch:
        """``base`` joined with ``vehicles``, cached. Consecutive frames usually differ
        by a vehicle or two (the moving UGV): the unchanged ones keep one cached batch
        with the base and only the changed ones are appended to it. Entries are keyed by
        the base and the vehicles' hashes (computed once) and checked for equality."""
        if not vehicles:
            return base
        vs = tuple(vehicles)
        try:
            hs = tuple(map(hash, vs))
        except TypeError:  # a vehicle with an unhashable field: no caching
            return concat_batches([base, *_batches_of(vs, self.lighting)])
        with self._lock:
            hit = self._combos.get((key, hs))
            last = self._last
        if hit is not None and hit[0] == vs:
            return hit[1]
        old = [h in last for h in hs]
        stable = tuple(v for v, o in zip(vs, old) if o)
        changed = [v for v, o in zip(vs, old) if not o]
        joined = None
        if stable and changed:
            skey = (key, tuple(h for h, o in zip(hs, old) if o))
            with self._lock:
                got = self._combos.get(skey)
            if got is not None and got[0] == stable:
                joined = got[1]
            else:
                joined = _concat_fixed([base, *_batches_of(stable, self.lighting)])
                self._store(skey, stable, joined)
        if joined is not None:
            out = _concat_fixed([joined, *_batches_of(changed, self.lighting)])
        else:
            out = _concat_fixed([base, *_batches_of(vs, self.lighting)])
        self._store((key, hs), vs, out)
        self._last = frozenset(hs)
        return out

    def _store(self, key: tuple, vehicles: tuple, batch: Batch) -> None:
        with self._lock:
            self._combos[key] = (vehicles, batch)
            self._combos.move_to_end(key)
            while len(self._combos) > 2 * SUBSETS:
                self._combos.popitem(last=False)

    @classmethod
    def for_town(cls, town: Town, lighting: Lighting = DEFAULT) -> Scene:
        """The compiled scene of ``town`` lit by ``lighting``, built on first use and
        cached (another lighting re-lights the compiled arrays, it compiles nothing)."""

        def build() -> Scene:
            if lighting == DEFAULT:
                return cls(_compiled_town(town), Trees.of(town), parked=_parked(town))
            base = cls.for_town(town)
            scene = cls(base.batch.relit(lighting), base.trees, lighting, base.parked)
            scene.__dict__["grid"] = base.grid
            return scene

        return cls._cache.get((town_key(town), lighting), build)


def _compiled_town(town: Town) -> Batch:
    """The town's buildings, parked vehicles and bridge decks compiled, read from the disk
    cache when this code compiled them before (compiling Town10HD takes a few tenths of a
    second, reading it a few milliseconds)."""
    fp = code_fingerprint("models.py", "batch.py", "lighting.py", "palette.py")
    folder = cache.cache_dir("scene")
    path = folder / f"{cache.cache_key('scene', town_key(town), fp)}.npz" if folder else None
    if path is not None and path.is_file():
        try:
            with np.load(io.BytesIO(path.read_bytes())) as data:
                return Batch(**{name: data[name] for name in data.files})
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile):
            pass  # damaged or from another layout: compiled again below
    groups = [building_parts(b) for b in town.buildings]
    groups += [vehicle_parts(v) for v in town.parked]
    groups += [deck_parts(d) for d in town.decks]
    batch = compile_parts(groups)
    if path is not None:
        buf = io.BytesIO()
        np.savez(buf, **{f.name: getattr(batch, f.name) for f in dataclasses.fields(batch)})
        cache.atomic_write(path, buf.getvalue())
    return batch


def _parked(town: Town) -> frozenset:
    try:
        return frozenset(town.parked)
    except TypeError:  # an unhashable field
        return frozenset()
