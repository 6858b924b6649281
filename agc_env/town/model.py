"""The town: everything static that the simulator, the cameras and the metrics share.

World frame: right-handed, metres, x east, y north, z up, yaw counter-clockwise from +x,
in radians. Polygons are ``(N, 2)`` float64 arrays, counter-clockwise, not closed (the
first point is not repeated). A ``Town`` is plain data plus a few cached queries; it is
built by :mod:`agc_env.town.opendrive` (real maps) or :mod:`agc_env.town.procedural`.
"""

from __future__ import annotations

import functools
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

from agc_env.town.masks import TiledMask
from agc_env.town.masks import rasterize_polygons as rasterize_polygons  # its home was here

LANE_TYPES = ("driving", "shoulder", "sidewalk", "median")
"""Surface types a town's lane polygons are grouped by."""

DECK_HEIGHT = 2.5
"""Metres above the ground from which a road surface is a deck: a level of its own
(a bridge or a raised ramp) that cars below pass under and cars on it cannot leave."""

NONE_LANE_WARN_SHARE = 0.05
"""Dropped ``none`` lanes warn from this share of the driving area (Town10HD's two, at
the edges of its roads, are 1.7 %)."""

RGB = tuple[int, int, int]


def _public_state(obj) -> dict:
    """An object's ``__dict__`` without its cached private queries (``_name`` entries):
    what a pickled town keeps (the caches are rebuilt on first use)."""
    return {k: v for k, v in obj.__dict__.items() if not k.startswith("_")}


@dataclass(frozen=True)
class Building:
    """A building: footprint polygon (CCW, metres) extruded to ``height`` metres."""

    footprint: np.ndarray
    height: float
    roof_color: RGB = (150, 150, 150)
    wall_color: RGB = (190, 180, 170)

    @functools.cached_property
    def centroid(self) -> np.ndarray:
        return self.footprint.mean(axis=0)


@dataclass(frozen=True)
class Tree:
    """A tree: trunk at (x, y), crown of ``radius`` metres, top at ``height`` metres."""

    x: float
    y: float
    radius: float
    height: float
    trunk_radius: float = 0.25


@dataclass(frozen=True)
class Vehicle:
    """A vehicle box: centre (x, y), heading ``yaw``, size in metres, a colour.

    ``kind`` is ``"car"``, ``"van"`` or ``"truck"``; ``color_name`` is the word an
    instruction would use ("red", "white", ...). Used for parked dressing, the target
    truck, distractors and (with a changing pose) the UGV itself when drawn.
    """

    x: float
    y: float
    yaw: float
    length: float
    width: float
    height: float
    color: RGB
    color_name: str
    kind: str = "car"
    id: str = ""

    def corners(self) -> np.ndarray:
        """The footprint's four corners, CCW, as a ``(4, 2)`` array."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        hl, hw = self.length / 2, self.width / 2
        local = np.array([[hl, -hw], [hl, hw], [-hl, hw], [-hl, -hw]])
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.array([self.x, self.y])


@dataclass(frozen=True)
class Marking:
    """A painted line: polyline ``points`` (N, 2), ``style`` solid|dashed|double,
    ``color`` white|yellow, ``width`` metres."""

    points: np.ndarray
    style: str = "solid"
    color: str = "white"
    width: float = 0.15


@dataclass(frozen=True)
class Deck:
    """A piece of road surface raised :data:`DECK_HEIGHT` or more above the ground:
    ``polygon`` (N, 2) of surface type ``kind`` (see :data:`LANE_TYPES`), its top at
    height ``z`` (m). Decks are not in :attr:`Town.lanes` (the ground's surfaces), but
    :meth:`Town.on_surface` counts them."""

    kind: str
    polygon: np.ndarray
    z: float


@dataclass(frozen=True)
class Railing:
    """A barrier along the outer edge of a raised road: polyline ``points`` (N, 2) with
    the road's height ``z`` (N,) at each point. Physics puts the stretches at deck height
    on the deck's level and the lower ones (ramps) on the ground's."""

    points: np.ndarray
    z: np.ndarray


@dataclass(frozen=True)
class LaneCenterline:
    """The centreline of one driving lane as a polyline with its width.

    ``direction`` is +1 if traffic flows from ``points[0]`` to ``points[-1]``, -1 if the
    other way. ``successors`` / ``predecessors`` hold the ids of connected lanes. ``z``
    (N,) is the lane's height at each point (None: on the ground).
    """

    id: str
    road: str
    points: np.ndarray
    width: float
    junction: bool = False
    direction: int = 1
    successors: tuple[str, ...] = ()
    predecessors: tuple[str, ...] = ()
    z: np.ndarray | None = None


@dataclass(frozen=True)
class Landmark:
    """A named place an instruction can refer to: ``kind`` junction|park|boulevard|
    plaza|tower|..., a position and a short description ("the five-way junction")."""

    kind: str
    x: float
    y: float
    description: str


@dataclass(frozen=True)
class LoadReport:
    """What a town import kept and dropped, for the user to check a map against.

    Attributes:
        source: the path or generator spec.
        roads: roads in the map (OpenDRIVE ``<road>`` elements, or generated segments).
        junctions: junctions in the map.
        lanes_kept: lanes (one per lane section) by source lane type, that became a surface.
        lanes_dropped: lanes with a non-zero width whose type has no surface here, by type.
        dropped_area: their area in m2.
        driving_area: area of the driving surface, m2.
        extent: ``(width, height)`` of the road network's bounding box, metres.
        elevation: ``(min, max)`` road elevation, metres.
        levels: number of distinct road levels where roads cross (1 = no bridges).
    """

    source: str
    roads: int
    junctions: int
    lanes_kept: dict[str, int]
    lanes_dropped: dict[str, int]
    dropped_area: float
    driving_area: float
    extent: tuple[float, float]
    elevation: tuple[float, float] = (0.0, 0.0)
    levels: int = 1

    @property
    def warnings(self) -> list[str]:
        """What a user should be warned of: lanes of a type this import does not know
        (dropped whatever their size), and ``none`` lanes (by the OpenDRIVE standard the
        space at a road's edge, with no content) only when they cover at least
        :data:`NONE_LANE_WARN_SHARE` of the driving area, which hints at road drawn as
        ``none``. Everything dropped is listed by :meth:`summary` all the same."""
        unknown = {k: n for k, n in self.lanes_dropped.items() if k != "none"}
        share = self.dropped_area / max(self.driving_area, 1e-9)
        if not unknown and not (self.lanes_dropped and share >= NONE_LANE_WARN_SHARE):
            return []
        kinds = ", ".join(f"{n} {k!r}" for k, n in sorted(self.lanes_dropped.items()))
        return [
            f"{self.source}: dropped {sum(self.lanes_dropped.values())} lanes with no surface"
            f" type here ({kinds}; {self.dropped_area:.0f} m2, {100 * share:.1f} % of the"
            " driving area); the town's .report lists the import"
        ]

    def summary(self) -> str:
        """One line per fact, for logs and ``agc-vln suite``."""
        kept = ", ".join(f"{k} {n}" for k, n in sorted(self.lanes_kept.items())) or "none"
        dropped = ", ".join(f"{k} {n}" for k, n in sorted(self.lanes_dropped.items()))
        dropped = f"{dropped} ({self.dropped_area:.0f} m2)" if dropped else "none"
        lo, hi = (v + 0.0 for v in self.elevation)  # no "-0.0"
        return "\n".join(
            [
                f"{self.source}: {self.roads} roads, {self.junctions} junctions",
                f"  lanes kept: {kept}",
                f"  lanes dropped: {dropped}",
                f"  driving area {self.driving_area:.0f} m2,"
                f" extent {self.extent[0]:.0f} x {self.extent[1]:.0f} m",
                f"  elevation {lo:.1f}..{hi:.1f} m, {self.levels} road level(s)",
            ]
        )


@dataclass(eq=False)
class RoadGraph:
    """An undirected graph over sampled lane-centreline points.

    ``nodes`` is ``(N, 2)``; ``edges`` is a list of ``(i, j, length)``. Cars in this
    simulator (as in CARLA-Air's path tracker) may drive against the lane direction, so
    the graph is undirected; neighbouring lanes of one road are linked sideways. ``z``
    (N,) is each node's height (None: all on the ground): roads that cross at different
    heights are not linked.
    """

    nodes: np.ndarray
    edges: list[tuple[int, int, float]]
    z: np.ndarray | None = None

    def __getstate__(self) -> dict:
        return _public_state(self)

    def nearest_node(self, xy) -> int:
        d = np.linalg.norm(self.nodes - np.asarray(xy, dtype=float)[:2], axis=1)
        return int(np.argmin(d))


@dataclass(eq=False)
class Town:
    """A town: road surfaces, road graph, dressing, and the map border.

    Compared and hashed by identity: a loaded town is treated as immutable.

    Attributes:
        name: e.g. ``"Town10HD"`` or ``"procedural-7"``.
        lanes: surface polygons by type (see :data:`LANE_TYPES`); they may overlap.
        centerlines: the driving lanes' centrelines.
        graph: the road graph (see :class:`RoadGraph`).
        junctions: junction areas as polygons (convex hulls of their connecting roads).
        crosswalks: crosswalk rectangles as polygons.
        markings: painted lines.
        buildings, trees, parked: static dressing.
        landmarks: named places for instructions.
        areas: other ground surfaces by kind: ``"grass"`` (parks, verges, meadows),
            ``"plaza"`` (paved squares), ``"parking"`` (car parks), ``"field"``,
            ``"field_dry"``, ``"forest"`` (the ground of a wood), ``"track"`` (farm
            tracks and yards), ``"water"``; drawn under the dressing.
        decks: raised road surfaces (:class:`Deck`), a level above the ground.
        railings: barriers along the edges of raised roads (:class:`Railing`).
        bounds: ``(x_min, y_min, x_max, y_max)`` of the whole map, border included.
        source: the path or generator spec it was built from.
        report: what the import kept and dropped (:class:`LoadReport`), if known.
    """

    name: str
    lanes: dict[str, list[np.ndarray]]
    centerlines: list[LaneCenterline]
    graph: RoadGraph
    junctions: list[np.ndarray] = field(default_factory=list)
    crosswalks: list[np.ndarray] = field(default_factory=list)
    markings: list[Marking] = field(default_factory=list)
    buildings: list[Building] = field(default_factory=list)
    trees: list[Tree] = field(default_factory=list)
    parked: list[Vehicle] = field(default_factory=list)
    landmarks: list[Landmark] = field(default_factory=list)
    areas: dict[str, list[np.ndarray]] = field(default_factory=dict)
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    source: str = ""
    report: LoadReport | None = None
    decks: list[Deck] = field(default_factory=list)
    railings: list[Railing] = field(default_factory=list)

    MASK_RESOLUTION = 0.25  # metres per cell of the cached surface masks

    def __getstate__(self) -> dict:
        return _public_state(self)

    # -- cached rasters of the surfaces, for fast point queries ---------------------------

    @functools.cached_property
    def _mask_transform(self) -> tuple[float, float, int, int]:
        x0, y0, x1, y1 = self.bounds
        res = self.MASK_RESOLUTION
        return x0, y1, int(np.ceil((x1 - x0) / res)) + 1, int(np.ceil((y1 - y0) / res)) + 1

    def surface_tiles(self, lane_type: str) -> TiledMask:
        """The cells of ``lane_type`` surface (ground and decks) at
        :attr:`MASK_RESOLUTION` m/cell, as a :class:`TiledMask` (only the tiles that hold
        road cost memory); ``"deck"`` gives every deck of any type. Row 0 is the northern
        edge (``y = bounds[3]``), column 0 the western edge. Built on first use per type.
        """
        masks = self.__dict__.setdefault("_surface_masks", {})
        if lane_type not in masks:
            x0, y1, w, h = self._mask_transform
            polys = [d.polygon for d in self.decks if lane_type in ("deck", d.kind)]
            if lane_type != "deck":
                polys += list(self.lanes.get(lane_type, []))
            masks[lane_type] = TiledMask.rasterize(polys, x0, y1, self.MASK_RESOLUTION, (h, w))
        return masks[lane_type]

    def surface_mask(self, lane_type: str) -> np.ndarray:
        """:meth:`surface_tiles` as a dense boolean grid (a new array of a byte per cell
        of the town's bounding box: for pictures; point queries use :meth:`on_surface`)."""
        return self.surface_tiles(lane_type).dense()

    def world_to_mask(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns of the mask cells holding points ``xy`` (N, 2)."""
        x0, y1, w, h = self._mask_transform
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        col = np.floor((xy[:, 0] - x0) / self.MASK_RESOLUTION).astype(int)
        row = np.floor((y1 - xy[:, 1]) / self.MASK_RESOLUTION).astype(int)
        return row, col

    def on_surface(self, xy, lane_type: str = "driving") -> np.ndarray:
        """Whether each point of ``xy`` (N, 2) lies on a ``lane_type`` surface."""
        mask = self.surface_tiles(lane_type)
        row, col = self.world_to_mask(xy)
        inside = (row >= 0) & (row < mask.shape[0]) & (col >= 0) & (col < mask.shape[1])
        out = np.zeros(len(row), bool)
        out[inside] = mask[row[inside], col[inside]]
        return out

    def is_drivable(self, x: float, y: float) -> bool:
        """Whether (x, y) lies on a driving lane."""
        return bool(self.on_surface([[x, y]], "driving")[0])

    def surface_area(self, lane_type: str = "driving") -> float:
        """Area in m2 of the union of ``lane_type`` polygons (from the cached mask)."""
        return float(self.surface_tiles(lane_type).sum()) * self.MASK_RESOLUTION**2

    def shortest_drivable_path(self, start, goal) -> tuple[float, np.ndarray]:
        """Length (m) and polyline (N, 2) of the shortest path on the road graph.

        ``start`` and ``goal`` are (x, y) points anywhere near the roads; they are joined
        to their nearest graph nodes by straight segments, which are counted.
        """
        from agc_env.town.graph import shortest_path

        return shortest_path(self.graph, start, goal)


_T = TypeVar("_T")


def per_town(build: Callable[[Town], _T]) -> Callable[[Town], _T]:
    """``build(town)`` made once per town and kept while the town lives (towns hash by
    identity; the cache holds them weakly)."""
    cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    @functools.wraps(build)
    def cached(town: Town) -> _T:
        out = cache.get(town)
        if out is None:
            out = cache[town] = build(town)
        return out

    return cached
