"""The painter: draws compiled objects and trees through a pinhole, far to near.

Both cameras are pinholes (the downward camera looks down, the forward camera along the
car), so one painter serves both: objects are sorted far to near by the horizontal
distance from the camera, back faces are culled, faces crossing the near plane are
clipped in camera coordinates. Point arrays are laid out as rows x, y, z (numpy is slow
on many 3-vectors). A frame is planned as a list of cv2 calls with painter's sort keys
(object distance, solid, face, decal), sorted once and run in one loop; only visible
faces reach cv2, a face's runs of same-coloured windows are one cv2.fillPoly call, and
tree crowns are the polygons cv2.circle would draw.
"""

from __future__ import annotations

import functools
import operator
from dataclasses import dataclass

import cv2
import numpy as np

from agc_env.sensors import palette
from agc_env.sensors.batch import Batch, Scene, concat_batches
from agc_env.sensors.lighting import DEFAULT, Lighting
from agc_env.sensors.models import Trees
from agc_env.town.model import Vehicle

SHIFT = 4  # sub-pixel bits for cv2 drawing
_SCALE = 1 << SHIFT
SMALL_FACE_PX = 30.0  # faces smaller than this (px^2) are drawn without anti-aliasing
TINY_PX = 6.0  # objects smaller than this across (px) are drawn as their tops only
TINY_TREE_PX = 2.5  # trees with a smaller crown radius (px) are one unshaded disc
MIN_RIM_PX = 0.5  # roof rims narrower than this in the image (px) are not drawn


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
    underside_px: float = 0.0  # skip wheels and underbodies of objects smaller (px across)
    lighting: Lighting = DEFAULT  # shades the trees' crowns (faces are lit in the batch)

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


def _fog_palette(colors, k: np.ndarray | None, n: int) -> np.ndarray:
    """Each of a few ``colors`` for ``n`` objects blended towards the haze by factors
    ``k`` (n,): ``(len(colors), n, 3)`` uint8, as :func:`_fog_color` of each, at once."""
    c = np.asarray(colors, np.uint8)
    if k is None:
        return np.broadcast_to(c[:, None], (len(c), n, 3))
    haze = np.asarray(palette.HAZE, np.float32)
    cf = c.astype(np.float32)[:, None]
    kf = np.clip(k, 0, 1)[None, :, None].astype(np.float32)
    return np.rint(cf + (haze - cf) * kf).astype(np.uint8)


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
    n = 1
    for a in (item, solid, face, sub):  # (a loop, not np.ndim: this runs ~20 times a frame)
        if isinstance(a, (list, np.ndarray)) and (isinstance(a, list) or a.ndim):
            n = len(a)
            break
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
    # level of detail by an object's size in the image: no wheels under small vehicles,
    # only the tops of tiny objects (their walls and windows are slivers of a pixel)
    size_px = view.f * fx.extent / np.maximum(np.minimum.reduceat(z[:nv], fx.vstart), near)
    if view.underside_px > 0 and b.underside.any():
        small = size_px < view.underside_px
        vis_solid &= ~(b.underside & small[fx.group_of_solid])
    # (only where the camera looks down on them: seen from below, their sides show)
    tiny = (size_px < TINY_PX)[fx.group_of_solid] & (C[2] > fx.top_z)
    vis_solid &= ~(tiny & (b.detail | b.underside))
    vis = vis_solid[fx.solid_of]

    nx = b.nxt
    facing = C @ fx.normal_t - fx.nb > 1e-9
    cand = vis & facing & ~tiny[fx.solid_of]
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
        dsel = drawn & (~front | (area >= view.min_decal_face_px)) & (fx.decal_area > 0)
        # a face in front whose decals are all too small to draw keeps none: a decal on
        # a face, all of it at depth >= zmin, covers at most area * f^2 * rho / zmin^2 px
        # (rho: the largest ray length / depth at the face's corners); twice that
        # leaves room for decals standing a little off their face
        j = np.flatnonzero(dsel & front)
        if len(j):
            corners = np.stack([j, nx[j], j + nv, nx[j] + nv])
            cx, cy, cz = x[corners], y[corners], z[corners]
            rho = (np.sqrt(cx * cx + cy * cy + cz * cz) / cz).max(axis=0)
            most = 2 * fx.decal_area[j] * view.f**2 * rho / cz.min(axis=0) ** 2
            dsel[j[most < view.min_decal_px]] = False
        if dsel.any():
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
        # a top with a rim drawn over its edge needs no anti-aliasing (which doubles the
        # cost of a large polygon, and roofs are the largest ones)
        # (a rim under half a pixel wide is left out: drawn a pixel wide, it would
        # outline every roof of a small frame)
        rim_px = b.outline_width[sel] * view.f / np.maximum(pct[2, i0s], 1e-3)
        rimmed = b.has_outline[sel] & view.details & ~tiny[sel] & (rim_px >= MIN_RIM_PX)
        line = np.where(rimmed, cv2.LINE_8, cv2.LINE_AA)
        for kind, m in ((_FCP, tops_whole & convex), (_FP, tops_whole & ~convex)):
            j = np.flatnonzero(m)
            if len(j):
                pts = [ft[i0:i1] for i0, i1 in zip(i0s[j].tolist(), i1s[j].tolist())]
                ops.add(
                    kind,
                    pts if kind == _FCP else [[p] for p in pts],
                    tcol[j].tolist(),
                    line[j].tolist(),
                    keys[j],
                )
        j = np.flatnonzero(tops_whole & rimmed)
        if len(j):
            s_out = sel[j]
            th = np.maximum(1, np.rint(rim_px[j])).astype(int)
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
_RING_MIN = (_SCALE // 2, 2 * _SCALE, 4 * _SCALE)  # per ring, fixed-point px
_RING_SIZE = np.array([ring[1] for ring in _RINGS])  # radius / the crown's
_RING_OFFSET = np.array([ring[2] for ring in _RINGS])  # centre towards the sun / radius
_RING_MIN_FX = np.array(_RING_MIN)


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


def _add_discs(ops: _Ops, cu, cv, radii, cols, line, keys: np.ndarray) -> None:
    """Filled discs as convex polygons, like cv2.circle draws them (a polygon with a
    vertex every 90, 30 or 18 degrees below 3, 10 or 15 px radius) but with a vertex
    every 10 degrees up to 40 px (5 above, as cv2), which looks the same and is cheaper.
    Centres ``cu, cv`` and ``radii`` in fixed point; ``line`` the cv2 line type (of
    each, or of all)."""
    line = np.broadcast_to(line, radii.shape)
    step = _DISC_STEP[np.minimum((radii + _SCALE // 2) >> SHIFT, len(_DISC_STEP) - 1)]
    steps = np.unique(step).tolist()
    for d in steps:
        cos, sin = _unit_circle(d)
        if len(steps) == 1:
            cu_, cv_, r_, c_, k_, l_ = cu, cv, radii, cols, keys, line
        else:
            idx = np.flatnonzero(step == d)
            cu_, cv_, r_, c_, k_, l_ = cu[idx], cv[idx], radii[idx], cols[idx], keys[idx], line[idx]
        poly = np.empty((len(r_), len(cos), 2), np.int32)
        rr = r_[:, None].astype(float)
        poly[..., 0] = np.rint(cu_[:, None] + rr * cos)
        poly[..., 1] = np.rint(cv_[:, None] + rr * sin)
        ops.add(_FCP, list(poly), c_.tolist(), l_.tolist(), k_)


def _plan_trees(view: View, trees: Trees, ops: _Ops, item0: int) -> np.ndarray:
    """Add the trees' crowns (three shaded discs) and trunks; returns the distance of
    each tree in view, whose item ids are ``item0 + i``, and (last, +inf) the item of
    the trees too small for shading, drawn first and together."""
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
    rad = v.f * r[idx] / cc[2, idx]
    tiny = rad < TINY_TREE_PX
    if tiny.any():
        _add_tiny_trees(v, ops, cc[:, idx[tiny]], rad[tiny], dist[idx[tiny]], item0)
        idx, rad = idx[~tiny], rad[~tiny]
        item0 += 1
    n = len(idx)
    if not n:
        return np.full(1, np.inf)
    cc, r = cc[:, idx], r[idx]
    u, w = _image(v, cc)
    # the lit side of a crown faces the sun: its direction in the image
    su, sw = _image(v, _camera(v, crown[:, idx] + v.lighting.sun[:, None] * (0.5 * r)))
    du, dw = su - u, sw - w
    norm = np.maximum(np.sqrt(du * du + dw * dw), 1e-9)
    du /= norm
    dw /= norm
    k = v.fog(dist[idx]) if v.fog is not None else None
    fogged = _fog_palette([*(ring[0] for ring in _RINGS), palette.TRUNK], k, n)
    items = item0 + np.arange(n)
    # the three rings of every tree at once: arrays (ring, tree)
    o = _RING_OFFSET[:, None] * rad
    cu = np.rint((np.clip(u + du * o, -_LIMIT, _LIMIT) - 0.5) * _SCALE).astype(np.int64)
    cv = np.rint((np.clip(w + dw * o, -_LIMIT, _LIMIT) - 0.5) * _SCALE).astype(np.int64)
    rr = np.rint(rad * _RING_SIZE[:, None] * _SCALE).astype(np.int64)
    big = rr >= _RING_MIN_FX[:, None]
    ring, tree = np.nonzero(big)
    line = np.where(ring == 0, cv2.LINE_AA, cv2.LINE_8)
    keys = _keys(items[tree], 0, 0, ring + 1)
    _add_discs(ops, cu[big], cv[big], rr[big], fogged[ring, tree], line, keys)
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
        wide = 2 * trees.trunk[idx] * v.f >= np.maximum(pc[:, 0, 2], v.near)  # >= 1 px
        tok = np.flatnonzero(
            (pc[..., 2] >= v.near).all(axis=1) & (v.C[2] < trees.height[idx]) & wide
        )
        tq = _fx(np.clip(v.project(pc[tok]), -_LIMIT, _LIMIT))
        tcols = fogged[len(_RINGS)][tok].tolist()
        ops.add(_FCP, list(tq), tcols, cv2.LINE_AA, _keys(items[tok], 0, 0, 0))
    out = dist[idx] - r
    return np.concatenate([[np.inf], out]) if tiny.any() else out


def _add_tiny_trees(view: View, ops: _Ops, cc: np.ndarray, rad: np.ndarray, dist, item: int):
    """Trees a few pixels across: one dark diamond-to-octagon each, all in one
    cv2.fillPoly call per (haze-quantised) colour. They are drawn before every object
    (their painter's order is lost, and so is the even-odd overlap of two crowns: a pixel
    or two)."""
    u, w = _image(view, cc)
    cos, sin = _unit_circle(45)
    poly = np.empty((len(u), len(cos), 2), np.int32)
    rr = np.maximum(rad, 0.5)[:, None] * _SCALE
    poly[..., 0] = np.rint((u[:, None] - 0.5) * _SCALE + rr * cos)
    poly[..., 1] = np.rint((w[:, None] - 0.5) * _SCALE + rr * sin)
    dark = _RINGS[0][0]
    if view.fog is None:
        ops.add(_FP, [list(poly)], [list(dark)], cv2.LINE_8, _keys(item, 0, 0, 0))
        return
    level = np.round(np.asarray(view.fog(dist), float) * 8).astype(np.int64)
    # one call per haze level, in the order of the levels (their sort keys)
    order = np.argsort(level, kind="stable")
    level = level[order]
    starts = np.flatnonzero(np.diff(level, prepend=-1))
    q = level[starts]
    cols = _fog_palette([dark], q / 8, len(q))[0].tolist()
    polys = list(poly[order])
    ends = [*starts[1:].tolist(), len(order)]
    pts = [polys[a:b] for a, b in zip(starts.tolist(), ends)]
    ops.add(_FP, pts, cols, cv2.LINE_8, _keys(item, 0, 0, q))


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


def paint_scene(
    img: np.ndarray, view: View, scene: Scene, vehicles: list[Vehicle], region=None
) -> None:
    """:func:`paint_objects` for a list of vehicles, with the combined batch cached; with
    a ``region`` (the convex ground polygon the view can see), only what stands there is
    projected."""
    if region is None:
        paint_batch(img, view, scene.with_vehicles(vehicles), scene.trees)
    else:
        paint_batch(img, view, *scene.visible(region, vehicles))
