"""Import an OpenDRIVE (``.xodr``) road network as an undressed :class:`~agc_env.town.Town`.

OpenDRIVE's inertial frame (x east, y north) is the simulator's world frame: nothing is
flipped. Road elevation is imported (superelevation is not): a road's surfaces more than
:data:`~agc_env.town.model.DECK_HEIGHT` up become :class:`~agc_env.town.model.Deck`
pieces (a level of their own: bridges, raised ramps), raised roads get railings along
their outer edges, centrelines and the road graph carry heights (roads crossing at
different heights are not joined), and markings stop where a road rises onto a deck.
Supported: plan-view ``line``, ``arc``, ``spiral``, ``poly3`` and ``paramPoly3``
(``arcLength`` and ``normalized``), ``laneOffset``, lane sections, piecewise width
polynomials, left/right lanes, lane and road links, junction connecting roads,
``elevation``, ``roadMark`` lines and crosswalk objects. Reference lines are sampled
every ~1 m, more densely where they curve.

The result has road surfaces, centrelines, markings, crosswalks, junction hulls, junction
landmarks, the road graph and bounds with room for the building band; buildings and
trees come from :func:`agc_env.town.city.dress_town`.
"""

from __future__ import annotations

import dataclasses
import os
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from agc_env.town.city import BORDER_MARGIN, describe_junctions
from agc_env.town.graph import build_road_graph
from agc_env.town.model import (
    DECK_HEIGHT,
    Deck,
    Landmark,
    LaneCenterline,
    LoadReport,
    Marking,
    Railing,
    Town,
    rasterize_polygons,
)
from agc_env.town.planning import ccw, signed_area

LANE_TYPE_MAP: dict[str, str] = {
    **dict.fromkeys(
        (
            "driving",
            "bidirectional",
            "entry",
            "exit",
            "onramp",
            "offramp",
            "connectingramp",
            "bus",
            "taxi",
            "hov",
            "mwyentry",
            "mwyexit",
        ),
        "driving",
    ),
    **dict.fromkeys(
        (
            "shoulder",
            "border",
            "parking",
            "curb",
            "stop",
            "biking",
            "roadworks",
            "tram",
            "rail",
            "special1",
            "special2",
            "special3",
        ),
        "shoulder",
    ),
    "sidewalk": "sidewalk",
    "walking": "sidewalk",
    "median": "median",
    "restricted": "median",
}
"""OpenDRIVE lane type (lower case) -> surface type; unlisted types (``none``) are dropped
and counted in the town's :class:`~agc_env.town.model.LoadReport`."""

MARK_STYLES: dict[str, str] = {
    "solid": "solid",
    "broken": "dashed",
    "botts dots": "dashed",
    "solid solid": "double",
    "solid broken": "double",
    "broken solid": "double",
    "broken broken": "double",
}
"""OpenDRIVE ``roadMark`` type -> :class:`Marking` style; others (none, curb, grass) skipped."""

MAX_STEP = 1.0  # m between reference-line samples on straight roads
MIN_STEP = 0.25  # m, the densest sampling on tight curves
ANGLE_STEP = 0.05  # rad of heading change allowed between samples
CHUNK = 24  # samples per lane polygon, so long curved lanes stay simple polygons
MIN_CENTERLINE_WIDTH = 1.0  # m; narrower driving lanes (tapers) get no centreline
RAIL_HEIGHT = 0.8  # m: roads this high get railings along their outer edges
RAISED_CHUNK = 6  # samples per surface piece of a raised road (each on one level)


class OpenDriveError(ValueError):
    """An OpenDRIVE document that cannot be read or makes no sense."""


# -- parsed records -------------------------------------------------------------------------


@dataclass
class _Cubics:
    """Piecewise cubic polynomials ``a + b ds + c ds^2 + d ds^3`` starting at ``starts``."""

    starts: np.ndarray
    coeffs: np.ndarray  # (n, 4)

    @classmethod
    def parse(cls, elements, key: str) -> _Cubics:
        rows = sorted(
            (_f(e, key), _f(e, "a"), _f(e, "b"), _f(e, "c"), _f(e, "d")) for e in elements
        )
        if not rows:
            return cls(np.zeros(1), np.zeros((1, 4)))
        arr = np.array(rows, dtype=float)
        return cls(arr[:, 0], arr[:, 1:])

    def __call__(self, s: np.ndarray) -> np.ndarray:
        i = np.clip(np.searchsorted(self.starts, s, side="right") - 1, 0, len(self.starts) - 1)
        ds = s - self.starts[i]
        a, b, c, d = self.coeffs[i].T
        return a + ds * (b + ds * (c + ds * d))


@dataclass
class _Geometry:
    s: float
    x: float
    y: float
    hdg: float
    length: float
    kind: str
    params: dict[str, float]
    _table: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def evaluate(self, ds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World x, y, heading at distances ``ds`` from this geometry's start."""
        ds = np.clip(ds, 0.0, self.length)
        if self.kind == "arc" and abs(self.params["curvature"]) > 1e-12:
            k = self.params["curvature"]
            h = self.hdg + k * ds
            return (
                self.x + (np.sin(h) - np.sin(self.hdg)) / k,
                self.y - (np.cos(h) - np.cos(self.hdg)) / k,
                h,
            )
        if self.kind in ("line", "arc"):
            c, s = np.cos(self.hdg), np.sin(self.hdg)
            return self.x + ds * c, self.y + ds * s, np.full_like(ds, self.hdg)
        ts, tx, ty, th = self.table()
        return np.interp(ds, ts, tx), np.interp(ds, ts, ty), np.interp(ds, ts, th)

    def max_curvature(self) -> float:
        if self.kind == "line":
            return 0.0
        if self.kind == "arc":
            return abs(self.params["curvature"])
        ts, _, _, th = self.table()
        if len(ts) < 2:
            return 0.0
        return float(np.max(np.abs(np.diff(th)) / np.maximum(np.diff(ts), 1e-9)))

    def table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A dense (s, x, y, heading) table for curves without a closed form."""
        if self._table is None:
            self._table = self._build_table()
        return self._table

    def _build_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = int(min(max(np.ceil(self.length / 0.05), 16), 20000))
        p = self.params
        if self.kind == "spiral":
            c0, c1 = p["curvStart"], p["curvEnd"]
            s = np.linspace(0.0, self.length, n + 1)
            dc = (c1 - c0) / max(self.length, 1e-12)
            mid = (s[:-1] + s[1:]) / 2
            theta_mid = c0 * mid + 0.5 * dc * mid**2
            ds = np.diff(s)
            u = np.concatenate([[0.0], np.cumsum(np.cos(theta_mid) * ds)])
            v = np.concatenate([[0.0], np.cumsum(np.sin(theta_mid) * ds)])
            theta = c0 * s + 0.5 * dc * s**2
        else:
            if self.kind == "poly3":
                # u runs along the local x axis; the arc length is at least u.
                q = np.linspace(0.0, self.length, n + 1)
                u = q
                v = p["a"] + q * (p["b"] + q * (p["c"] + q * p["d"]))
                du = np.ones_like(q)
                dv = p["b"] + q * (2 * p["c"] + 3 * q * p["d"])
            elif self.kind == "paramPoly3":
                q_end = 1.0 if p.get("normalized", 1.0) else self.length
                q = np.linspace(0.0, q_end, n + 1)
                u = p["aU"] + q * (p["bU"] + q * (p["cU"] + q * p["dU"]))
                v = p["aV"] + q * (p["bV"] + q * (p["cV"] + q * p["dV"]))
                du = p["bU"] + q * (2 * p["cU"] + 3 * q * p["dU"])
                dv = p["bV"] + q * (2 * p["cV"] + 3 * q * p["dV"])
            else:
                raise OpenDriveError(f"unsupported geometry {self.kind!r}")
            seg = np.hypot(np.diff(u), np.diff(v))
            s = np.concatenate([[0.0], np.cumsum(seg)])
            if self.kind == "poly3" and s[-1] > self.length:
                keep = int(np.searchsorted(s, self.length)) + 1
                s, u, v, du, dv = s[:keep], u[:keep], v[:keep], du[:keep], dv[:keep]
            elif s[-1] > 0:
                s = s * (self.length / s[-1])  # paramPoly3: trust the declared length
            theta = np.unwrap(np.arctan2(dv, du))
        c, sn = np.cos(self.hdg), np.sin(self.hdg)
        return s, self.x + u * c - v * sn, self.y + u * sn + v * c, self.hdg + theta


@dataclass
class _Lane:
    id: int
    type: str
    width: _Cubics
    border: _Cubics | None
    marks: list[tuple[float, str, str, float]]  # sOffset, type, colour, width
    predecessors: tuple[int, ...]
    successors: tuple[int, ...]


@dataclass
class _Section:
    s: float
    left: list[_Lane]  # ids 1, 2, ... (centre outward)
    right: list[_Lane]  # ids -1, -2, ...
    center_marks: list[tuple[float, str, str, float]]


@dataclass
class _Link:
    kind: str  # "road" | "junction"
    id: str
    contact: str  # "start" | "end" | ""


@dataclass
class _Road:
    id: str
    junction: str
    length: float
    lht: bool
    geometries: list[_Geometry]
    offset: _Cubics
    sections: list[_Section]
    predecessor: _Link | None
    successor: _Link | None
    objects: list[ET.Element] = field(default_factory=list)
    elevation: _Cubics | None = None

    @property
    def in_junction(self) -> bool:
        return self.junction not in ("-1", "")


@dataclass
class _Connection:
    incoming: str
    connecting: str
    contact: str
    lane_links: list[tuple[int, int]]


def _f(e: ET.Element, key: str, default: float | None = 0.0) -> float:
    v = e.get(key)
    if v is None:
        if default is None:
            raise OpenDriveError(f"<{e.tag}> lacks attribute {key!r}")
        return default
    try:
        return float(v)
    except ValueError as exc:
        raise OpenDriveError(f"<{e.tag}> has a non-numeric {key}={v!r}") from exc


def _parse_geometry(g: ET.Element) -> _Geometry:
    base = (_f(g, "s"), _f(g, "x"), _f(g, "y"), _f(g, "hdg"), _f(g, "length", None))
    if len(g) == 0:
        raise OpenDriveError("<geometry> without a shape element")
    shape = g[0]
    kind = shape.tag
    if kind == "line":
        params: dict[str, float] = {}
    elif kind == "arc":
        params = {"curvature": _f(shape, "curvature", None)}
    elif kind == "spiral":
        params = {"curvStart": _f(shape, "curvStart"), "curvEnd": _f(shape, "curvEnd")}
    elif kind == "poly3":
        params = {k: _f(shape, k) for k in "abcd"}
    elif kind == "paramPoly3":
        params = {k: _f(shape, k) for k in ("aU", "bU", "cU", "dU", "aV", "bV", "cV", "dV")}
        params["normalized"] = float(shape.get("pRange", "normalized") != "arcLength")
    else:
        raise OpenDriveError(f"unsupported plan-view geometry <{kind}>")
    return _Geometry(*base, kind=kind, params=params)


def _parse_marks(lane: ET.Element) -> list[tuple[float, str, str, float]]:
    marks = [
        (
            _f(m, "sOffset"),
            (m.get("type") or "none").strip().lower(),
            (m.get("color") or "white").strip().lower(),
            _f(m, "width", 0.12) or 0.12,
        )
        for m in lane.findall("roadMark")
    ]
    return sorted(marks)


def _link_ids(lane: ET.Element, tag: str) -> tuple[int, ...]:
    return tuple(int(e.get("id", "0")) for e in lane.findall(f"link/{tag}"))


def _parse_lane(e: ET.Element) -> _Lane:
    borders = e.findall("border")
    widths = e.findall("width")
    return _Lane(
        id=int(e.get("id", "0")),
        type=(e.get("type") or "none").lower(),
        width=_Cubics.parse(widths, "sOffset"),
        border=_Cubics.parse(borders, "sOffset") if borders and not widths else None,
        marks=_parse_marks(e),
        predecessors=_link_ids(e, "predecessor"),
        successors=_link_ids(e, "successor"),
    )


def _parse_link(e: ET.Element | None) -> _Link | None:
    if e is None:
        return None
    return _Link(e.get("elementType", "road"), e.get("elementId", ""), e.get("contactPoint", ""))


def _parse_road(r: ET.Element) -> _Road:
    rid = r.get("id", "?")
    try:
        geoms = sorted(
            (_parse_geometry(g) for g in r.findall("planView/geometry")), key=lambda g: g.s
        )
        if not geoms:
            raise OpenDriveError("no plan-view geometry")
        sections = []
        for sec in sorted(r.findall("lanes/laneSection"), key=lambda e: _f(e, "s")):
            left = sorted((_parse_lane(e) for e in sec.findall("left/lane")), key=lambda x: x.id)
            right = sorted((_parse_lane(e) for e in sec.findall("right/lane")), key=lambda x: -x.id)
            center = sec.find("center/lane")
            sections.append(
                _Section(_f(sec, "s"), left, right, [] if center is None else _parse_marks(center))
            )
        if not sections:
            raise OpenDriveError("no lane sections")
        rule = (r.get("rule") or "RHT").upper()
        return _Road(
            id=rid,
            junction=r.get("junction", "-1"),
            length=_f(r, "length", None),
            lht=rule == "LHT",
            geometries=geoms,
            offset=_Cubics.parse(r.findall("lanes/laneOffset"), "s"),
            sections=sections,
            predecessor=_parse_link(r.find("link/predecessor")),
            successor=_parse_link(r.find("link/successor")),
            objects=[o for o in r.findall("objects/object")],
            elevation=_elevation(r),
        )
    except ValueError as exc:  # bad numbers as well as OpenDriveError
        raise OpenDriveError(f"road {rid}: {exc}") from exc


def _elevation(r: ET.Element) -> _Cubics | None:
    """The road's elevation profile, or None if it is flat at height 0."""
    profile = _Cubics.parse(r.findall("elevationProfile/elevation"), "s")
    return profile if np.abs(profile.coeffs).max() > 1e-9 else None


def _parse_junctions(root: ET.Element) -> dict[str, list[_Connection]]:
    out: dict[str, list[_Connection]] = {}
    for j in root.findall("junction"):
        conns = []
        for c in j.findall("connection"):
            links = [
                (int(ll.get("from", "0")), int(ll.get("to", "0"))) for ll in c.findall("laneLink")
            ]
            conns.append(
                _Connection(
                    c.get("incomingRoad", ""),
                    c.get("connectingRoad", ""),
                    c.get("contactPoint", "start"),
                    links,
                )
            )
        out[j.get("id", "?")] = conns
    return out


# -- geometry -------------------------------------------------------------------------------


@dataclass
class _Sampled:
    """A road's reference line sampled at ``s``."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    hdg: np.ndarray
    offset: np.ndarray
    z: np.ndarray  # elevation of the reference line

    def lateral(self, sl: slice, t: np.ndarray) -> np.ndarray:
        """Points at lateral offsets ``t`` (left positive) from the reference line."""
        h = self.hdg[sl]
        return np.column_stack([self.x[sl] - t * np.sin(h), self.y[sl] + t * np.cos(h)])

    def at(self, s: float) -> tuple[float, float, float]:
        i = int(np.clip(np.searchsorted(self.s, s), 1, len(self.s) - 1))
        s0, s1 = self.s[i - 1], self.s[i]
        w = 0.0 if s1 <= s0 else float(np.clip((s - s0) / (s1 - s0), 0.0, 1.0))
        h0, h1 = self.hdg[i - 1], self.hdg[i]
        h1 = h0 + (h1 - h0 + np.pi) % (2 * np.pi) - np.pi
        return (
            float(self.x[i - 1] + w * (self.x[i] - self.x[i - 1])),
            float(self.y[i - 1] + w * (self.y[i] - self.y[i - 1])),
            float(h0 + w * (h1 - h0)),
        )


def _sample_road(road: _Road) -> _Sampled:
    pieces = []
    for g in road.geometries:
        k = g.max_curvature()
        step = MAX_STEP if k < 1e-9 else float(np.clip(ANGLE_STEP / k, MIN_STEP, MAX_STEP))
        n = max(int(np.ceil(g.length / step)), 1)
        pieces.append(g.s + np.linspace(0.0, g.length, n + 1)[:-1])
    breaks = [road.offset.starts, [road.length]]
    if road.elevation is not None:
        breaks.append(road.elevation.starts)
    for sec in road.sections:
        breaks.append([sec.s])
        for lane in (*sec.left, *sec.right):
            breaks.append(sec.s + lane.width.starts)
            breaks.append(sec.s + np.array([m[0] for m in lane.marks] or [0.0]))
    s = np.concatenate(pieces + [np.asarray(b, dtype=float) for b in breaks])
    s = np.unique(np.clip(s, 0.0, road.length))
    s = s[np.concatenate([[True], np.diff(s) > 1e-3])]
    if s[-1] < road.length:
        s[-1] = road.length
    starts = np.array([g.s for g in road.geometries])
    gi = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(starts) - 1)
    x, y, h = np.empty_like(s), np.empty_like(s), np.empty_like(s)
    for i, g in enumerate(road.geometries):
        m = gi == i
        if m.any():
            x[m], y[m], h[m] = g.evaluate(s[m] - g.s)
    z = road.elevation(s) if road.elevation is not None else np.zeros_like(s)
    return _Sampled(s, x, y, h, road.offset(s), z)


def strip_pieces(
    inner: np.ndarray, outer: np.ndarray, chunk: int = CHUNK
) -> list[tuple[np.ndarray, int, int]]:
    """The strip between two boundary polylines as CCW polygons of at most ``chunk``
    samples, each with the sample range ``[a, b)`` it covers."""
    n = len(inner)
    pieces = []
    for a in range(0, max(n - 1, 1), chunk - 1):
        b = min(a + chunk, n)
        p = np.concatenate([inner[a:b], outer[a:b][::-1]])
        if signed_area(p) < 0:
            p = p[::-1]
        pieces.append((np.ascontiguousarray(p), a, b))
    return pieces


def strip_polygons(inner: np.ndarray, outer: np.ndarray) -> list[np.ndarray]:
    """The strip between two boundary polylines as CCW polygons of at most CHUNK samples."""
    return [p for p, _, _ in strip_pieces(inner, outer)]


def convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of ``points`` (N, 2) as a CCW polygon."""
    hull = cv2.convexHull(np.asarray(points, dtype=np.float32)).reshape(-1, 2).astype(float)
    return ccw(hull)


# -- the import -----------------------------------------------------------------------------


@dataclass
class _Built:
    lanes: dict[str, list[np.ndarray]] = field(
        default_factory=lambda: {"driving": [], "shoulder": [], "sidewalk": [], "median": []}
    )
    centerlines: dict[tuple[str, int, int], LaneCenterline] = field(default_factory=dict)
    markings: list[Marking] = field(default_factory=list)
    crosswalks: list[np.ndarray] = field(default_factory=list)
    junction_points: dict[str, list[np.ndarray]] = field(default_factory=dict)
    decks: list[Deck] = field(default_factory=list)
    railings: list[Railing] = field(default_factory=list)
    kept: Counter = field(default_factory=Counter)  # source lane type -> lanes
    dropped: Counter = field(default_factory=Counter)
    dropped_area: float = 0.0


def _build_road(road: _Road, smp: _Sampled, out: _Built) -> None:
    n_sec = len(road.sections)
    for k, sec in enumerate(road.sections):
        s1 = road.sections[k + 1].s if k + 1 < n_sec else road.length
        i0 = int(np.searchsorted(smp.s, sec.s - 1e-6))
        i1 = int(np.searchsorted(smp.s, s1 + 1e-6))
        if i1 - i0 < 2:
            continue
        sl = slice(i0, i1)
        ds = smp.s[sl] - sec.s
        base = smp.offset[sl]
        z = smp.z[sl]
        raised = bool(z.max() >= RAIL_HEIGHT)
        if sec.center_marks and not road.in_junction:
            _add_marks(out, sec.center_marks, ds, smp.lateral(sl, base), z)
        for side, lanes in ((1, sec.left), (-1, sec.right)):
            inner_t = base
            outer_t = base
            for lane in lanes:
                if lane.border is not None:  # outer limit as t from the reference line
                    outer_t = side * np.abs(lane.border(ds))
                else:
                    outer_t = inner_t + side * np.maximum(lane.width(ds), 0.0)
                width = np.abs(outer_t - inner_t)
                kind = LANE_TYPE_MAP.get(lane.type)
                if width.max() > 0.01:
                    if kind is None:
                        out.dropped[lane.type] += 1
                        mean_width = (width[1:] + width[:-1]) / 2
                        out.dropped_area += float((mean_width * np.diff(ds)).sum())
                    else:
                        out.kept[lane.type] += 1
                if kind is not None and width.max() > 0.01:
                    inner = smp.lateral(sl, inner_t)
                    outer = smp.lateral(sl, outer_t)
                    _add_surface(out, kind, inner, outer, z if raised else None)
                    if road.in_junction and kind == "driving":
                        out.junction_points.setdefault(road.junction, []).extend([inner, outer])
                if kind == "driving" and width.max() >= MIN_CENTERLINE_WIDTH:
                    forward = (side < 0) != road.lht
                    lid = (road.id, k, lane.id)
                    out.centerlines[lid] = LaneCenterline(
                        id=f"{road.id}:{k}:{lane.id}",
                        road=road.id,
                        points=smp.lateral(sl, (inner_t + outer_t) / 2),
                        width=float(width.mean()),
                        junction=road.in_junction,
                        direction=1 if forward else -1,
                        z=z.copy() if raised else None,
                    )
                if lane.marks and not road.in_junction:
                    _add_marks(out, lane.marks, ds, smp.lateral(sl, outer_t), z)
                inner_t = outer_t
            if raised and lanes and not road.in_junction:
                _add_railings(out, smp.lateral(sl, outer_t), z)


def _add_surface(out: _Built, kind: str, inner, outer, z: np.ndarray | None) -> None:
    """A lane's strip: on the ground, or (raised roads) in short pieces each on the
    ground or a deck by its mean height."""
    if z is None:
        out.lanes[kind].extend(strip_polygons(inner, outer))
        return
    for poly, a, b in strip_pieces(inner, outer, RAISED_CHUNK):
        height = float(z[a:b].mean())
        if height >= DECK_HEIGHT:
            out.decks.append(Deck(kind, poly, height))
        else:
            out.lanes[kind].append(poly)


def _add_railings(out: _Built, edge: np.ndarray, z: np.ndarray) -> None:
    """Railings along ``edge`` wherever the road stands :data:`RAIL_HEIGHT` or more up."""
    up = np.concatenate([[0], (z >= RAIL_HEIGHT).astype(np.int8), [0]])
    starts, stops = np.nonzero(np.diff(up) == 1)[0], np.nonzero(np.diff(up) == -1)[0]
    for a, b in zip(starts, stops, strict=True):
        a, b = max(a - 1, 0), min(b + 1, len(z))
        if b - a >= 2:
            out.railings.append(Railing(edge[a:b].copy(), z[a:b].copy()))


def _add_marks(out: _Built, marks, ds: np.ndarray, line: np.ndarray, z: np.ndarray) -> None:
    """Markings along ``line`` for roadMark records; equal neighbours become one line.
    Decks carry no paint (they are drawn as slabs): marks stop where the road rises."""
    runs: list[list] = []  # [start, end, style, colour, width]
    for i, (s_off, mtype, color, width) in enumerate(marks):
        s_end = marks[i + 1][0] if i + 1 < len(marks) else np.inf
        style = MARK_STYLES.get(mtype)
        color = "yellow" if color in ("yellow", "orange") else "white"
        if style is None:
            continue
        if runs and runs[-1][1] == s_off and runs[-1][2:] == [style, color, width]:
            runs[-1][1] = s_end
        else:
            runs.append([s_off, s_end, style, color, width])
    ground = z < DECK_HEIGHT
    for s_off, s_end, style, color, width in runs:
        m = (ds >= s_off - 1e-6) & (ds <= s_end + 1e-6) & ground
        edges = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
        for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0], strict=True):
            if b - a >= 2:
                pts = np.ascontiguousarray(line[a:b])
                out.markings.append(Marking(pts, style, color, float(width)))


def _crosswalk(smp: _Sampled, obj: ET.Element) -> np.ndarray | None:
    s, t = _f(obj, "s"), _f(obj, "t")
    x, y, h = smp.at(s)
    px, py = x - t * np.sin(h), y + t * np.cos(h)
    yaw = h + _f(obj, "hdg")
    local = [(_f(c, "u"), _f(c, "v")) for c in obj.findall("outline/cornerLocal")]
    if local:
        uv = np.array(local)
        c, sn = np.cos(yaw), np.sin(yaw)
        pts = np.column_stack(
            [px + uv[:, 0] * c - uv[:, 1] * sn, py + uv[:, 0] * sn + uv[:, 1] * c]
        )
    else:
        road_pts = []
        for c in obj.findall("outline/cornerRoad"):
            cx, cy, ch = smp.at(_f(c, "s"))
            ct = _f(c, "t")
            road_pts.append((cx - ct * np.sin(ch), cy + ct * np.cos(ch)))
        if road_pts:
            pts = np.array(road_pts)
        else:
            hl, hw = _f(obj, "length") / 2, _f(obj, "width") / 2
            if hl <= 0 or hw <= 0:
                return None
            c, sn = np.cos(yaw), np.sin(yaw)
            uv = np.array([[hl, -hw], [hl, hw], [-hl, hw], [-hl, -hw]])
            pts = np.column_stack(
                [px + uv[:, 0] * c - uv[:, 1] * sn, py + uv[:, 0] * sn + uv[:, 1] * c]
            )
    if len(pts) > 1 and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    return ccw(pts) if len(pts) >= 3 else None


def _link_lanes(
    roads: dict[str, _Road], junctions: dict[str, list[_Connection]], built: _Built
) -> list[LaneCenterline]:
    """Fill successors/predecessors (in the direction of traffic) from OpenDRIVE links."""

    def end_section(road_id: str, contact: str) -> int:
        return 0 if contact != "end" else len(roads[road_id].sections) - 1

    def along(road: _Road, k: int, lane: _Lane, forward: bool) -> list[tuple[str, int, int]]:
        ids = lane.successors if forward else lane.predecessors
        last = len(road.sections) - 1
        if (forward and k < last) or (not forward and k > 0):
            return [(road.id, k + (1 if forward else -1), j) for j in ids]
        link = road.successor if forward else road.predecessor
        if link is None:
            return []
        if link.kind == "road" and link.id in roads:
            return [(link.id, end_section(link.id, link.contact), j) for j in ids]
        if link.kind == "junction":
            return [
                (c.connecting, end_section(c.connecting, c.contact), to)
                for c in junctions.get(link.id, [])
                if c.incoming == road.id and c.connecting in roads
                for frm, to in c.lane_links
                if frm == lane.id
            ]
        return []

    succ: dict[str, set[str]] = {cl.id: set() for cl in built.centerlines.values()}
    pred: dict[str, set[str]] = {cl.id: set() for cl in built.centerlines.values()}
    for (rid, k, lid), cl in built.centerlines.items():
        road = roads[rid]
        sec = road.sections[k]
        lane = next(ln for ln in (*sec.left, *sec.right) if ln.id == lid)
        ahead, behind = (
            {cl2.id for key in along(road, k, lane, fwd) if (cl2 := built.centerlines.get(key))}
            for fwd in (True, False)
        )
        s_, p_ = (ahead, behind) if cl.direction > 0 else (behind, ahead)
        succ[cl.id] |= s_
        pred[cl.id] |= p_
    # links are often given on one side only (junction connections): make them mutual
    for a in list(succ):
        for b in succ[a]:
            pred[b].add(a)
        for b in pred[a]:
            succ[b].add(a)
    return [
        dataclasses.replace(
            cl, successors=tuple(sorted(succ[cl.id])), predecessors=tuple(sorted(pred[cl.id]))
        )
        for cl in built.centerlines.values()
    ]


_XML_STARTS = (b"<", b"\xef\xbb\xbf", b"\xff\xfe", b"\xfe\xff")  # '<' or a BOM


def read_xodr(path: str | os.PathLike) -> bytes:
    """The bytes of an ``.xodr`` file: a non-empty regular file that starts like XML.

    Only the file's content is ever read as the document (never a path it may hold);
    a file that is empty or does not start with ``<`` is refused after its first bytes.
    Raises :class:`OpenDriveError` naming the file.
    """
    p = Path(path)
    try:
        if not p.is_file():
            raise OpenDriveError(f"{p}: not a regular file")
        with p.open("rb") as fh:
            head = fh.read(4096).lstrip()
            if not head:
                raise OpenDriveError(f"{p}: the file is empty")
            if not head.startswith(_XML_STARTS):
                shown = head[:24].decode("utf-8", "replace")
                raise OpenDriveError(f"{p}: not an XML document (it starts with {shown!r})")
            return head + fh.read()
    except OSError as exc:
        raise OpenDriveError(f"{p}: cannot read: {exc.strerror or exc}") from exc


def parse_opendrive(
    source: str | bytes | os.PathLike,
    *,
    name: str | None = None,
    margin: float = BORDER_MARGIN,
    where: str | None = None,
) -> Town:
    """Build an undressed :class:`Town` from an OpenDRIVE document.

    ``source`` is the document itself (``str`` or ``bytes``) or a path (any
    ``os.PathLike``, e.g. a :class:`pathlib.Path`; read with :func:`read_xodr`). A
    string is always the document, never a file name. ``where`` names the source in
    errors and :attr:`Town.source` (default: the path, or ``"<xodr text>"``). ``margin``
    (m) is added around the road surfaces in :attr:`Town.bounds`, room for the building
    band :func:`~agc_env.town.city.dress_town` puts outside the outer roads. Raises
    :class:`OpenDriveError` (a ``ValueError``) naming the source and the problem if the
    document is unreadable or malformed. The town's :attr:`~Town.report` says what was
    kept and dropped.
    """
    if isinstance(source, (str, bytes)):
        data, stem = source, "opendrive"
        where = where or "<xodr text>"
    else:
        data, stem = read_xodr(source), Path(source).stem
        where = where or str(source)
    if not data.strip():
        raise OpenDriveError(f"{where}: the document is empty")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise OpenDriveError(f"{where}: not well-formed XML ({exc})") from exc
    if root.tag != "OpenDRIVE":
        raise OpenDriveError(f"{where}: root element is <{root.tag}>, not <OpenDRIVE>")
    try:
        roads = {r.id: r for r in map(_parse_road, root.findall("road"))}
        junctions = _parse_junctions(root)
        if not roads:
            raise OpenDriveError("no roads")
        built = _Built()
        samples = []
        for road in roads.values():
            if road.length <= 0:
                continue
            smp = _sample_road(road)
            samples.append(smp)
            _build_road(road, smp, built)
            for obj in road.objects:
                if (obj.get("type") or "").lower() == "crosswalk":
                    poly = _crosswalk(smp, obj)
                    if poly is not None:
                        built.crosswalks.append(poly)
        centerlines = _link_lanes(roads, junctions, built)
    except (ValueError, IndexError, KeyError) as exc:  # OpenDriveError is a ValueError
        raise OpenDriveError(f"{where}: {exc}") from exc
    if not built.lanes["driving"]:
        raise OpenDriveError(f"{where}: no driving lanes")

    junction_polys, arms = [], []
    for jid, pts in built.junction_points.items():
        junction_polys.append(convex_hull(np.concatenate(pts)))
        arms.append(len({c.incoming for c in junctions.get(jid, [])}))
    all_pts = np.concatenate(
        [p for polys in built.lanes.values() for p in polys] + [d.polygon for d in built.decks]
    )
    lo, hi = all_pts.min(axis=0), all_pts.max(axis=0)
    town = Town(
        name=name or stem,
        lanes=built.lanes,
        centerlines=centerlines,
        graph=build_road_graph(centerlines),
        junctions=junction_polys,
        crosswalks=built.crosswalks,
        markings=built.markings,
        landmarks=describe_junctions(junction_polys, arms),
        bounds=(
            float(lo[0] - margin),
            float(lo[1] - margin),
            float(hi[0] + margin),
            float(hi[1] + margin),
        ),
        source=where,
        decks=built.decks,
        railings=built.railings,
    )
    bridges = _bridges(town)
    town.landmarks += bridges
    heights = [float(z) for z in (*[s.z.min() for s in samples], *[s.z.max() for s in samples])]
    town.report = LoadReport(
        source=where,
        roads=len(roads),
        junctions=len(junctions),
        lanes_kept=dict(built.kept),
        lanes_dropped=dict(built.dropped),
        dropped_area=built.dropped_area,
        driving_area=town.surface_area("driving"),
        extent=(float(hi[0] - lo[0]), float(hi[1] - lo[1])),
        elevation=(min(heights), max(heights)),
        levels=2 if bridges else 1,
    )
    return town


def _bridges(town: Town) -> list[Landmark]:
    """A landmark where a deck passes over a ground road: "the bridge"."""
    if not town.decks:
        return []
    decks = [d.polygon for d in town.decks]
    pts = np.concatenate(decks)
    res = town.MASK_RESOLUTION
    x0, y0 = pts.min(axis=0) - 1.0
    x1, y1 = pts.max(axis=0) + 1.0
    shape = (int(np.ceil((y1 - y0) / res)), int(np.ceil((x1 - x0) / res)))
    # only the decks' bounding box: a long raised road must not cost the whole town
    ground = rasterize_polygons(town.lanes.get("driving", []), x0, y1, res, shape)
    over = rasterize_polygons(decks, x0, y1, res, shape) & ground
    if over.sum() * res**2 < 4.0:
        return []
    n, _, stats, centres = cv2.connectedComponentsWithStats(over.astype(np.uint8), connectivity=8)
    out = []
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] * res**2 >= 4.0:
            cx, cy = centres[k]
            x, y = x0 + (cx + 0.5) * res, y1 - (cy + 0.5) * res
            out.append(Landmark("bridge", float(x), float(y), "the bridge"))
    return out
