"""Where a vehicle can park: kerbside slots along driving lanes, bays in parking lots.

A kerb slot is a point on the outer edge of the carriageway (driving lanes plus any
shoulder), found by probing outward from the outermost lane of each road: a vehicle
parked there stands with its side ``KERB_GAP`` from the kerb, facing the lane's travel
direction; on a wide shoulder it stands on the shoulder, else partly in the lane. Lot
bays line the side of each ``town.areas["parking"]`` polygon nearest a road, nose
towards the lane. Kerb slots keep clear of junctions, all slots of crosswalks. Both the
town's parked dressing and the task generator (:mod:`agc_env.tasks`) draw from them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from agc_env.town.model import Town, Vehicle

KERB_SPACING = 2.0  # m between kerb slots along a lane
KERB_GAP = 0.2  # m between a parked vehicle's side and the kerb
JUNCTION_CLEARANCE = 8.0  # m from a slot's lane point to any junction area
CROSSWALK_CLEARANCE = 4.0
MAX_SHOULDER = 4.0  # m probed beyond the lane edge for the kerb
PROBE_STEP = 0.25
MIN_LANE_WIDTH = 2.5  # narrower lanes (tapers) get no slots
NEXT_LANE = 1.5  # m of driving surface beyond a lane's edge that is another lane
BAY_WIDTH = 3.2  # m, lot bays
LOT_ACCESS = 24.0  # m: a lot side this close to a lane centre faces the road


@dataclass(frozen=True, eq=False)
class ParkingSlots:
    """Parking slots of a town (arrays of length N).

    Attributes:
        edge: ``(N, 2)`` the kerb point (kerb slots) or the bay's front (lot bays).
        inward: ``(N, 2)`` unit vector from ``edge`` into the slot, away from the lane.
        yaw: ``(N,)`` the heading a vehicle parked here faces.
        kind: ``(N,)`` ``"kerb"`` or ``"lot"``.
        lane_xy: ``(N, 2)`` the nearest lane-centre point, where a car stops beside it.
        room: ``(N,)`` metres between the lane's edge and the kerb (0 without shoulder;
            for lot bays their depth).
    """

    edge: np.ndarray
    inward: np.ndarray
    yaw: np.ndarray
    kind: np.ndarray
    lane_xy: np.ndarray
    room: np.ndarray

    def __len__(self) -> int:
        return len(self.yaw)

    def center(self, i: int, length: float, width: float) -> tuple[float, float]:
        """Where a vehicle of this size parked in slot ``i`` has its centre."""
        depth = length if self.kind[i] == "lot" else width
        gap = 0.5 if self.kind[i] == "lot" else KERB_GAP
        c = self.edge[i] + self.inward[i] * (depth / 2 + gap)
        return float(c[0]), float(c[1])

    def on_shoulder(self, i: int, width: float) -> bool:
        """Whether a vehicle ``width`` wide parked in kerb slot ``i`` stays off the lane."""
        return self.kind[i] == "kerb" and self.room[i] >= width + KERB_GAP


def parking_slots(town: Town) -> ParkingSlots:
    """The town's kerb slots and lot bays (computed once per town)."""
    cached = town.__dict__.get("_parking_slots")
    if cached is None:
        cached = _build(town)
        town.__dict__["_parking_slots"] = cached
    return cached


def _build(town: Town) -> ParkingSlots:
    parts = [_kerb_slots(town), _lot_bays(town)]
    parts = [p for p in parts if len(p[0])]
    if not parts:
        return ParkingSlots(*_empty())
    edge, inward, yaw, kind, lane_xy, room = (np.concatenate(col) for col in zip(*parts))
    # kerb slots keep clear of junctions (lot bays are off the road: only of crosswalks)
    keep = (kind == "lot") | _clear_of(lane_xy, town.junctions, JUNCTION_CLEARANCE)
    keep &= _clear_of(edge, town.crosswalks, CROSSWALK_CLEARANCE)
    if town.decks:  # vehicles stand on the ground: none on a bridge or under one
        keep &= ~town.on_surface(lane_xy, "deck") & ~town.on_surface(edge, "deck")
    return ParkingSlots(edge[keep], inward[keep], yaw[keep], kind[keep], lane_xy[keep], room[keep])


def _empty() -> tuple:
    z2, z1 = np.zeros((0, 2)), np.zeros(0)
    return z2, z2, z1, np.zeros(0, dtype="<U4"), z2, z1


def _resample(points: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` m along a polyline (ends excluded) and unit tangents."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] < 2 * spacing:
        return np.zeros((0, 2)), np.zeros((0, 2))
    s = np.arange(spacing, cum[-1] - spacing / 2, spacing)
    p = np.column_stack([np.interp(s, cum, points[:, 0]), np.interp(s, cum, points[:, 1])])
    ahead = np.column_stack(
        [np.interp(s + 0.5, cum, points[:, 0]), np.interp(s + 0.5, cum, points[:, 1])]
    )
    behind = np.column_stack(
        [np.interp(s - 0.5, cum, points[:, 0]), np.interp(s - 0.5, cum, points[:, 1])]
    )
    t = ahead - behind
    return p, t / np.maximum(np.hypot(*t.T), 1e-9)[:, None]


def _kerb_slots(town: Town):
    pts, tang, half = [], [], []
    for lane in town.centerlines:
        if lane.junction or lane.width < MIN_LANE_WIDTH:
            continue
        p, t = _resample(np.asarray(lane.points, dtype=float), KERB_SPACING)
        if len(p):
            pts.append(p)
            tang.append(t * lane.direction)
            half.append(np.full(len(p), lane.width / 2))
    if not pts:
        return _empty()
    p, t, h = np.concatenate(pts), np.concatenate(tang), np.concatenate(half)
    yaw = np.arctan2(t[:, 1], t[:, 0])
    left = np.column_stack([-t[:, 1], t[:, 0]])
    probes = np.arange(PROBE_STEP, MAX_SHOULDER + 1e-9, PROBE_STEP)
    out = [[] for _ in range(6)]
    for side in (-1.0, 1.0):  # right of travel first, then left (one-way roads)
        n = side * left
        d = h[:, None] + probes[None, :]  # (N, P) distances from the lane centre
        q = (p[:, None, :] + n[:, None, :] * d[..., None]).reshape(-1, 2)
        drive = town.on_surface(q, "driving").reshape(d.shape)
        carriage = drive | town.on_surface(q, "shoulder").reshape(d.shape)
        median = town.on_surface(q, "median").reshape(d.shape)
        # the first probe off the carriageway is the kerb; a whole lane beside it is no
        # kerb (a sliver of driving surface, such as a taper, is)
        off = ~carriage
        first = np.where(off.any(axis=1), off.argmax(axis=1), -1)
        lead = np.where(~drive.all(axis=1), (~drive).argmax(axis=1), len(probes))
        ok = (first >= 0) & (lead * PROBE_STEP < NEXT_LANE)
        idx = np.clip(first, 0, None)
        rows = np.arange(len(p))
        ok &= ~median[rows, idx]
        kerb = d[rows, idx] - PROBE_STEP / 2
        edge = p + n * kerb[:, None]
        out[0].append(edge[ok])
        out[1].append(-n[ok])
        out[2].append(yaw[ok])
        out[3].append(np.full(int(ok.sum()), "kerb"))
        out[4].append(p[ok])
        out[5].append((kerb - h)[ok])
    return tuple(np.concatenate(col) for col in out)


def _lot_bays(town: Town):
    lots = town.areas.get("parking", [])
    cols = [[] for _ in range(6)]
    if not lots or not town.centerlines:
        return _empty()
    lane_pts = np.concatenate([np.asarray(c.points) for c in town.centerlines if not c.junction])
    for lot in lots:
        lot = np.asarray(lot, dtype=float)
        centre = lot.mean(axis=0)
        best = None
        for k in range(len(lot)):
            a, b = lot[k], lot[(k + 1) % len(lot)]
            length = float(np.hypot(*(b - a)))
            if length < BAY_WIDTH:
                continue
            mid = (a + b) / 2
            dist = float(np.min(np.hypot(*(lane_pts - mid).T)))
            if dist <= LOT_ACCESS and (best is None or dist < best[0]):
                best = (dist, a, b, length)
        if best is None:
            continue
        _, a, b, length = best
        along = (b - a) / length
        inward = np.array([-along[1], along[0]])
        if np.dot(centre - a, inward) < 0:
            inward = -inward
        depth = float(np.max((lot - a) @ inward))
        n_bays = int(length // BAY_WIDTH)
        s = (np.arange(n_bays) + 0.5) * BAY_WIDTH + (length - n_bays * BAY_WIDTH) / 2
        front = a + s[:, None] * along
        near = np.argmin(
            np.hypot(
                lane_pts[None, :, 0] - front[:, None, 0], lane_pts[None, :, 1] - front[:, None, 1]
            ),
            axis=1,
        )
        cols[0].append(front)
        cols[1].append(np.tile(inward, (n_bays, 1)))
        cols[2].append(np.full(n_bays, math.atan2(-inward[1], -inward[0])))  # nose to the lane
        cols[3].append(np.full(n_bays, "lot"))
        cols[4].append(lane_pts[near])
        cols[5].append(np.full(n_bays, depth))
    if not cols[0]:
        return _empty()
    return tuple(np.concatenate(c) for c in cols)


# -- geometry --------------------------------------------------------------------------------


def points_in_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test of ``points`` (N, 2) against ``poly`` (M, 2)."""
    x, y = points[:, 0:1], points[:, 1:2]
    a, b = poly, np.roll(poly, -1, axis=0)
    crosses = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return ((crosses & (x < xi)).sum(axis=1) % 2) == 1


def distance_to_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of each point to the polygon (0 inside)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    ap = points[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab**2).sum(-1), 1e-12), 0.0, 1.0)
    d = np.hypot(*(ap - t[..., None] * ab).transpose(2, 0, 1)).min(axis=1)
    d[points_in_polygon(points, poly)] = 0.0
    return d


def _clear_of(points: np.ndarray, polygons, clearance: float) -> np.ndarray:
    """Whether each point is more than ``clearance`` from every polygon."""
    keep = np.ones(len(points), bool)
    for poly in polygons:
        poly = np.asarray(poly, dtype=float)
        if len(poly) < 3:
            continue
        lo, hi = poly.min(axis=0) - clearance, poly.max(axis=0) + clearance
        near = np.nonzero(keep & np.all((points >= lo) & (points <= hi), axis=1))[0]
        if len(near):
            keep[near[distance_to_polygon(points[near], poly) <= clearance]] = False
    return keep


def footprints_overlap(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
    """Whether two convex polygons come closer than ``margin`` (separating axis test)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.column_stack([-edges[:, 1], edges[:, 0]])
        normals /= np.maximum(np.hypot(*normals.T), 1e-12)[:, None]
        pa, pb = a @ normals.T, b @ normals.T
        if np.any(
            (pa.max(axis=0) + margin < pb.min(axis=0)) | (pb.max(axis=0) + margin < pa.min(axis=0))
        ):
            return False
    return True


class Occupancy:
    """The town's static obstacles, to test whether a vehicle can stand somewhere."""

    def __init__(self, town: Town, vehicles: list[Vehicle] = ()):
        self.town = town
        self.vehicles: list[Vehicle] = [*town.parked, *vehicles]
        self._trees = np.array([[t.x, t.y, t.trunk_radius] for t in town.trees]).reshape(-1, 3)
        self._buildings = _index_buildings(town)

    def add(self, vehicle: Vehicle) -> None:
        self.vehicles.append(vehicle)

    def is_free(self, vehicle: Vehicle, clearance: float = 1.0) -> bool:
        """No building, tree trunk or vehicle within ``clearance`` of it."""
        corners = vehicle.corners()
        reach = math.hypot(vehicle.length, vehicle.width) / 2
        for other in self.vehicles:
            r = reach + math.hypot(other.length, other.width) / 2 + clearance
            if (other.x - vehicle.x) ** 2 + (other.y - vehicle.y) ** 2 < r * r and (
                footprints_overlap(corners, other.corners(), clearance)
            ):
                return False
        if len(self._trees):
            d = np.hypot(self._trees[:, 0] - vehicle.x, self._trees[:, 1] - vehicle.y)
            for k in np.nonzero(d < reach + self._trees[:, 2] + clearance)[0]:
                tx, ty, tr = self._trees[k]
                if distance_to_polygon(np.array([[tx, ty]]), corners)[0] < tr + clearance:
                    return False
        return not any(
            footprints_overlap(corners, footprint, clearance)
            for footprint in self._buildings.near(vehicle.x, vehicle.y, reach + clearance)
        )


class _BuildingIndex:
    """Building footprints in a uniform grid, for nearby-footprint queries."""

    CELL = 32.0

    def __init__(self, footprints: list[np.ndarray]):
        self.footprints = footprints
        self.cells: dict[tuple[int, int], list[int]] = {}
        for k, fp in enumerate(footprints):
            (x0, y0), (x1, y1) = fp.min(axis=0), fp.max(axis=0)
            for i in range(int(x0 // self.CELL), int(x1 // self.CELL) + 1):
                for j in range(int(y0 // self.CELL), int(y1 // self.CELL) + 1):
                    self.cells.setdefault((i, j), []).append(k)

    def near(self, x: float, y: float, r: float) -> list[np.ndarray]:
        found: set[int] = set()
        for i in range(int((x - r) // self.CELL), int((x + r) // self.CELL) + 1):
            for j in range(int((y - r) // self.CELL), int((y + r) // self.CELL) + 1):
                found.update(self.cells.get((i, j), ()))
        return [self.footprints[k] for k in sorted(found)]


@functools.lru_cache(maxsize=8)
def _index_buildings(town: Town) -> _BuildingIndex:
    return _BuildingIndex([np.asarray(b.footprint, dtype=float) for b in town.buildings])
