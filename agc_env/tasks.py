"""The task generator: start/target pairs with a given difficulty, dressed and described.

:func:`generate_tasks` draws ``n`` :class:`~agc_env.scenario.Scenario` objects on a town
so that each meets a :class:`TaskKnobs`: the distance by road and in a straight line,
where the target truck parks (at the kerb or in a parking lot, facing the lane), whether
it is inside the drone's first image, how many trucks share its colour or its kind and
how far from it they stand, whether a tree canopy or a building's shadow covers part of
it, and the drone's start altitude. Every task is checked reachable by road before it is
kept. Task ``i`` draws from its own stream (``seeding.stream(seed, "task/DIFFICULTY/i")``),
so a suite of 10 is the first 10 tasks of the suite of 50 with the same seed.

:data:`DIFFICULTIES` holds the presets: ``easy`` is the published geometry (40-60 m in a
straight line), ``medium`` 80-150 m by road with the target possibly out of view and
1-2 same-colour trucks, ``hard`` 150-300 m by road, out of view, 2-3 same-colour trucks
and a partly covered target. The measured facts of each task are in
:attr:`~agc_env.scenario.Scenario.properties`; :func:`measure_task` recomputes them from
the geometry.

Instructions name the nearest one or two landmarks within :data:`LANDMARK_RANGE` of the
target with one direction word, on a town of any size.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from agc_env.config import DownwardCameraConfig
from agc_env.frames import compass, wrap_angle
from agc_env.seeding import stream
from agc_env.town import Landmark, Town, Vehicle
from agc_env.town.graph import distances_from, nearest_nodes, resample_polyline
from agc_env.town.parking import (
    Occupancy,
    ParkingSlots,
    parking_slots,
    points_in_polygon,
)

TRUCK_COLORS: dict[str, tuple[int, int, int]] = {
    "red": (200, 35, 30),
    "blue": (30, 70, 200),
    "green": (40, 150, 60),
    "yellow": (235, 200, 30),
    "white": (235, 235, 230),
    "orange": (240, 120, 20),
    "black": (30, 30, 32),
    "silver": (165, 170, 175),
}
"""Colours trucks are painted in, by the word an instruction uses."""

CAR_COLORS: dict[str, tuple[int, int, int]] = {
    **TRUCK_COLORS,
    "dark blue": (25, 35, 90),
    "maroon": (110, 25, 35),
    "beige": (200, 185, 150),
}

TRUCK_KINDS = {
    # name -> (length, width, height)
    "box truck": (5.4, 2.3, 3.2),
    "delivery truck": (5.2, 2.2, 3.0),
    "cargo truck": (5.6, 2.35, 3.4),
}

GOAL_Z = 0.6  # the published goals' z in CARLA (the truck's spawn height)
PLACEMENTS = ("kerb", "lot")
OCCLUSIONS = ("none", "canopy", "shadow")
LANDMARK_RANGE = 60.0  # m: instructions name landmarks this close to the target
CANOPY_COVER = (0.15, 0.8)  # fraction of the roof under crowns that counts as "canopy"
SHADOW_COVER = 0.5  # fraction of the roof in a building's shadow that counts as "shadow"
START_CLEARANCE = 8.0  # m between the UGV's start and any parked vehicle
MAX_ATTEMPTS = 400  # per task


class TaskError(ValueError):
    """The knobs cannot be met on this town (or are invalid)."""


Range = tuple[float, float]


@dataclass(frozen=True)
class TaskKnobs:
    """What a generated task must look like. Ranges are inclusive ``(low, high)``;
    ``None`` leaves a property free.

    Attributes:
        road_distance: metres by road from the UGV's start to the target.
        straight_distance: metres in a straight line.
        placement: where the target may park: ``"kerb"`` (at the kerb or on a wide
            shoulder, along the lane) and/or ``"lot"`` (a bay of a parking lot, nose to
            the lane; only where the town has lots).
        lot_share: with both placements allowed and car parks in the town, the share of
            tasks whose target stands in a car park.
        in_view: the whole target inside the drone's first image (True), none of it
            (False), or either (None).
        same_color: how many other trucks have the target's colour (and another kind).
        same_kind: how many other trucks are of the target's kind (in another colour).
        confuser_distance: metres from the target to those trucks.
        other_trucks: trucks of another colour and kind.
        cars: parked cars around the target.
        distractor_distance: metres from the target to the other trucks and the cars.
        occlusion: what may cover the target's roof seen from above: ``"none"``,
            ``"canopy"`` (tree crowns over part of it), ``"shadow"`` (a building's
            shadow under the default sun over most of it); None: anything.
        uav_altitude: the drone's start height above the UGV's start, metres.
        time_budget, success_radius: T_max (s) and eps (m).
    """

    road_distance: Range | None = None
    straight_distance: Range | None = None
    placement: tuple[str, ...] = PLACEMENTS
    lot_share: float = 0.15
    in_view: bool | None = None
    same_color: tuple[int, int] = (0, 1)
    same_kind: tuple[int, int] = (0, 1)
    confuser_distance: Range = (12.0, 60.0)
    other_trucks: tuple[int, int] = (1, 2)
    cars: tuple[int, int] = (4, 8)
    distractor_distance: Range = (10.0, 60.0)
    occlusion: tuple[str, ...] | None = None
    uav_altitude: float = 60.0
    time_budget: float = 180.0
    success_radius: float = 5.0

    def __post_init__(self):
        for name in ("road_distance", "straight_distance", "confuser_distance"):
            _check_range(name, getattr(self, name), allow_none=name != "confuser_distance")
        _check_range("distractor_distance", self.distractor_distance, allow_none=False)
        for name in ("same_color", "same_kind", "other_trucks", "cars"):
            lo, hi = getattr(self, name)
            if not (0 <= lo <= hi <= 12) or int(lo) != lo or int(hi) != hi:
                raise TaskError(f"{name}: expected integers 0 <= low <= high <= 12, got {lo, hi}")
        if not self.placement or set(self.placement) - set(PLACEMENTS):
            raise TaskError(f"placement: choose from {PLACEMENTS}, got {self.placement!r}")
        if self.occlusion is not None and (
            not self.occlusion or set(self.occlusion) - set(OCCLUSIONS)
        ):
            raise TaskError(f"occlusion: choose from {OCCLUSIONS} or None, got {self.occlusion!r}")
        if not 0.0 <= self.lot_share <= 1.0:
            raise TaskError(f"lot_share: a fraction in [0, 1], got {self.lot_share!r}")
        if self.in_view not in (None, True, False):
            raise TaskError(f"in_view: True, False or None, got {self.in_view!r}")
        for name, lo in (("uav_altitude", 5.0), ("time_budget", 1.0), ("success_radius", 0.5)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= lo):
                raise TaskError(f"{name}: must be a finite number >= {lo}, got {v!r}")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TaskKnobs:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise TaskError(f"unknown task knobs {sorted(unknown)}; known: {sorted(names)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def _check_range(name: str, r, allow_none: bool) -> None:
    if r is None and allow_none:
        return
    try:
        lo, hi = (float(v) for v in r)
    except (TypeError, ValueError):
        raise TaskError(f"{name}: expected (low, high) metres, got {r!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
        raise TaskError(f"{name}: expected finite 0 <= low <= high, got {r!r}")


DIFFICULTIES: dict[str, TaskKnobs] = {
    "easy": TaskKnobs(
        road_distance=(40.0, 140.0),
        straight_distance=(40.0, 60.0),
        occlusion=("none",),
    ),
    "medium": TaskKnobs(
        road_distance=(80.0, 150.0),
        same_color=(1, 2),
        confuser_distance=(12.0, 80.0),
    ),
    "hard": TaskKnobs(
        road_distance=(150.0, 300.0),
        in_view=False,
        same_color=(2, 3),
        confuser_distance=(12.0, 80.0),
        occlusion=("canopy", "shadow"),
    ),
}
"""The difficulty presets (see the module docstring)."""


def knobs_for(difficulty: str = "easy", **overrides: Any) -> TaskKnobs:
    """The preset ``difficulty`` with ``overrides`` (knob name -> value) applied."""
    if difficulty not in DIFFICULTIES:
        raise TaskError(f"unknown difficulty {difficulty!r}: use {', '.join(DIFFICULTIES)}")
    base = DIFFICULTIES[difficulty].to_dict()
    base.update(overrides)
    return TaskKnobs.from_dict(base)


def make_vehicle(xy, yaw: float, size, color_name: str, kind: str, id: str) -> Vehicle:
    """A vehicle at ``xy`` heading ``yaw`` of ``size`` (length, width, height), painted
    ``color_name`` (from :data:`TRUCK_COLORS` for trucks, else :data:`CAR_COLORS`)."""
    length, width, height = size
    palette = TRUCK_COLORS if kind == "truck" else CAR_COLORS
    return Vehicle(
        x=float(xy[0]),
        y=float(xy[1]),
        yaw=float(wrap_angle(yaw)),
        length=float(length),
        width=float(width),
        height=float(height),
        color=palette[color_name],
        color_name=color_name,
        kind=kind,
        id=id,
    )


# -- measuring a task --------------------------------------------------------------------------


def roof_samples(v: Vehicle, nu: int = 7, nv: int = 3) -> np.ndarray:
    """Points spread over a vehicle's roof (its footprint), ``(nu * nv, 2)``."""
    u, w = np.meshgrid(
        (np.arange(nu) + 0.5) / nu - 0.5, (np.arange(nv) + 0.5) / nv - 0.5, indexing="ij"
    )
    c, s = math.cos(v.yaw), math.sin(v.yaw)
    lu, lw = u.ravel() * v.length, w.ravel() * v.width
    return np.column_stack([v.x + lu * c - lw * s, v.y + lu * s + lw * c])


def canopy_cover(town: Town, v: Vehicle) -> float:
    """The fraction of ``v``'s roof under tree crowns taller than it."""
    pts = roof_samples(v)
    covered = np.zeros(len(pts), bool)
    for t in town.trees:
        if t.height > v.height and math.hypot(t.x - v.x, t.y - v.y) < t.radius + v.length:
            covered |= np.hypot(pts[:, 0] - t.x, pts[:, 1] - t.y) <= t.radius
    return float(covered.mean())


def shadow_cover(town: Town, v: Vehicle) -> float:
    """The fraction of ``v``'s roof in the shadow of a building under the default sun."""
    from agc_env.sensors.lighting import DEFAULT  # the cameras' fixed look

    shadow_offset = DEFAULT.shadow_offset
    pts = roof_samples(v)
    covered = np.zeros(len(pts), bool)
    for b in town.buildings:
        if b.height <= v.height:
            continue
        off = shadow_offset(b.height - v.height)
        reach = float(np.hypot(*off)) + 40.0
        if np.hypot(*(b.centroid - (v.x, v.y))) > reach:
            continue
        hull = _convex_hull(np.concatenate([b.footprint, b.footprint + off]))
        covered |= points_in_polygon(pts, hull)
    return float(covered.mean())


def _convex_hull(points: np.ndarray) -> np.ndarray:
    from agc_env.town.opendrive import convex_hull

    return convex_hull(points)


def occlusion_of(town: Town, v: Vehicle) -> tuple[str, float, float]:
    """``(kind, canopy fraction, shadow fraction)``; kind is one of :data:`OCCLUSIONS`."""
    canopy, shadow = canopy_cover(town, v), shadow_cover(town, v)
    if CANOPY_COVER[0] <= canopy <= CANOPY_COVER[1]:
        kind = "canopy"
    elif shadow >= SHADOW_COVER and canopy < CANOPY_COVER[0]:
        kind = "shadow"
    elif canopy < 0.05 and shadow < 0.1:
        kind = "none"
    else:
        kind = "mixed"  # meets no category: never chosen when occlusion is constrained
    return kind, canopy, shadow


def in_start_view(v: Vehicle, uav_start, camera: DownwardCameraConfig | None = None) -> bool | None:
    """True if all of ``v`` is inside the drone's first image, False if none of it is,
    None if it is cut by the image's edge. ``uav_start`` is ``(x, y, z, yaw)``."""
    from agc_env.sensors.downward import DownwardCamera

    cam = DownwardCamera(camera or DownwardCameraConfig())
    corners = np.column_stack([v.corners(), np.full(4, v.height)])
    uv = cam.world_to_pixel(uav_start, corners)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
    if inside.all():
        return True
    # none of it: the footprint misses the image rectangle (test the roof's samples too)
    samples = np.column_stack([roof_samples(v, 9, 5), np.full(45, v.height)])
    suv = cam.world_to_pixel(uav_start, samples)
    hit = (suv[:, 0] >= 0) & (suv[:, 0] < cam.width) & (suv[:, 1] >= 0) & (suv[:, 1] < cam.height)
    return False if not (inside.any() or hit.any()) else None


def measure_task(town: Town, scenario) -> dict[str, Any]:
    """The facts of a scenario's task, measured from its geometry (what the knobs ask)."""
    t = scenario.target
    road, _ = town.shortest_drivable_path(scenario.ugv_start[:2], scenario.goal[:2])
    trucks = [d for d in scenario.distractors if d.kind == "truck"]
    kind_name = _kind_name(t)
    occ, canopy, shadow = occlusion_of(town, t)
    return {
        "road_distance": float(road),
        "straight_distance": float(math.dist(scenario.ugv_start[:2], scenario.goal[:2])),
        "in_view": in_start_view(t, scenario.uav_start),
        "same_color": sum(d.color_name == t.color_name for d in trucks),
        "same_kind": sum(_kind_name(d) == kind_name for d in trucks),
        "occlusion": occ,
        "canopy_cover": round(canopy, 3),
        "shadow_cover": round(shadow, 3),
        "uav_altitude": float(scenario.uav_start[2]),
    }


def _kind_name(v: Vehicle) -> str | None:
    for name, dims in TRUCK_KINDS.items():
        if (v.length, v.width, v.height) == dims:
            return name
    return None


# -- instructions ------------------------------------------------------------------------------

_TEMPLATES = (
    "Find the {color} {kind} {parked} {where}.",
    "Go to the {color} {kind}; it is {parked} {where}.",
    "The target is {article} {color} {kind} {parked} {where}. Reach it.",
    "Navigate to the {color} {kind} {parked} {where}.",
    "Locate the {color} {kind} {parked} {where} and get close to it.",
)
_PARKED = {
    "kerb": "parked at the kerb",
    "shoulder": "parked on the shoulder",
    "lot": "parked in the car park",
    "lane": "parked",
}
SECOND_LANDMARK_APART = 25.0  # m: a second landmark must be this far from the first
AMBIGUITY_RANGE = 150.0  # m: a landmark is "the X" if no other X is this close to the target


def place_landmarks(
    town: Town, x: float, y: float, skip: tuple[str, ...] = ()
) -> list[tuple[Landmark, str]]:
    """The one or two landmarks an instruction names for (x, y), with the names used.

    Only landmarks within :data:`LANDMARK_RANGE` count. The first is the nearest that is
    "the" one of its name within :data:`AMBIGUITY_RANGE` (else the nearest, as "a ...");
    a second, of another kind and at least :data:`SECOND_LANDMARK_APART` from the first,
    is added when there is one. Landmarks of a kind in ``skip`` closer than
    :data:`SECOND_LANDMARK_APART` are left out (the car park a truck stands in).
    """
    dist = [
        (d, lm)
        for lm in town.landmarks
        if not ((d := math.hypot(lm.x - x, lm.y - y)) < SECOND_LANDMARK_APART and lm.kind in skip)
    ]
    near = sorted((item for item in dist if item[0] <= LANDMARK_RANGE), key=lambda i: i[0])
    if not near:
        return []

    def name(lm: Landmark) -> str:
        rivals = any(
            o is not lm
            and o.description == lm.description
            and math.hypot(o.x - x, o.y - y) <= AMBIGUITY_RANGE
            for o in town.landmarks
        )
        desc = lm.description
        return "a " + desc[4:] if rivals and desc.startswith("the ") else desc

    ranked = sorted(near, key=lambda item: (name(item[1]).startswith("a "), item[0]))
    first = ranked[0][1]
    out = [(first, name(first))]
    for _, other in near:
        apart = math.hypot(other.x - first.x, other.y - first.y) > SECOND_LANDMARK_APART
        if apart and other.kind != first.kind and name(other) != out[0][1]:
            out.append((other, name(other)))
            break
    return out


def describe_place(town: Town, x: float, y: float, skip: tuple[str, ...] = ()) -> str:
    """Where (x, y) is, by :func:`place_landmarks` and one direction word, e.g.
    "about 25 m north of the T-junction, near the park" ("by the road" if none)."""
    chosen = place_landmarks(town, x, y, skip)
    if not chosen:
        return "by the road"
    (first, name), *rest = chosen
    d = math.hypot(x - first.x, y - first.y)
    if d < 12.0:
        where = f"next to {name}"
    else:
        side = compass(x - first.x, y - first.y)
        where = f"about {int(round(d / 5.0) * 5)} m {side} of {name}"
    for _, other_name in rest:
        where += f", near {other_name}"
    return where


def write_instruction(
    town: Town, target: Vehicle, kind_name: str, rng, placement: str = "lane"
) -> str:
    """This project's instruction for a target: colour, kind, how it is parked, and
    where (:func:`describe_place`)."""
    template = _TEMPLATES[int(rng.integers(len(_TEMPLATES)))]
    return template.format(
        article="an" if target.color_name[0] in "aeiou" else "a",
        color=target.color_name,
        kind=kind_name,
        parked=_PARKED.get(placement, "parked"),
        where=describe_place(town, target.x, target.y, ("car park",) if placement == "lot" else ()),
    )


# -- generation --------------------------------------------------------------------------------


@dataclass
class _TownIndex:
    """Per-town data the generator reuses across tasks."""

    town: Town
    slots: ParkingSlots
    starts: np.ndarray  # (M, 3) x, y, heading along traffic
    slot_nodes: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]]

    @classmethod
    def of(cls, town: Town) -> _TownIndex:
        cached = town.__dict__.get("_task_index")
        if cached is None:
            cached = cls(town, parking_slots(town), _start_samples(town), {})
            town.__dict__["_task_index"] = cached
        return cached

    def centres(self, length: float, width: float) -> tuple[np.ndarray, np.ndarray]:
        """Centres of a vehicle this size in every slot, and their nearest road nodes."""
        key = (length, width)
        if key not in self.slot_nodes:
            s = self.slots
            depth = np.where(s.kind == "lot", length, width)
            gap = np.where(s.kind == "lot", 0.5, 0.2)
            c = s.edge + s.inward * (depth / 2 + gap)[:, None]
            self.slot_nodes[key] = (c, nearest_nodes(self.town.graph, c))
        return self.slot_nodes[key]


def _start_samples(town: Town) -> np.ndarray:
    from agc_env.town.parking import JUNCTION_CLEARANCE, _clear_of

    out = []
    for lane in town.centerlines:
        if lane.junction or lane.width < 2.5:
            continue
        p = resample_polyline(np.asarray(lane.points, dtype=float), 4.0)
        if len(p) < 3:
            continue
        d = np.gradient(p, axis=0) * lane.direction
        out.append(np.column_stack([p[1:-1], np.arctan2(d[1:-1, 1], d[1:-1, 0])]))
    if not out:
        return np.zeros((0, 3))
    starts = np.concatenate(out)
    keep = _clear_of(starts[:, :2], town.junctions, JUNCTION_CLEARANCE / 2)
    if town.decks:  # the UGV starts on the ground, clear of bridges
        keep &= _clear_of(starts[:, :2], [d.polygon for d in town.decks], 10.0)
    return starts[keep]


def _count(rng: np.random.Generator, r: tuple[int, int]) -> int:
    return int(rng.integers(int(r[0]), int(r[1]) + 1))


def _in(value: float, r: Range | None) -> bool:
    return r is None or r[0] <= value <= r[1]


def generate_tasks(
    town: Town,
    *,
    town_spec: str,
    n: int,
    seed: int,
    knobs: TaskKnobs,
    name: str,
    difficulty: str | None = None,
):
    """``n`` scenarios on ``town`` meeting ``knobs`` (see the module docstring).

    Raises :class:`TaskError` naming the knob that cannot be met if a task cannot be
    drawn in :data:`MAX_ATTEMPTS` tries.
    """
    from agc_env.scenario import Scenario

    idx = _TownIndex.of(town)
    if len(idx.starts) == 0:
        raise TaskError(f"town {town.name!r} has no driving lanes to start on")
    placements = [p for p in knobs.placement if (idx.slots.kind == p).any()]
    if not placements:
        have = sorted(set(idx.slots.kind.tolist())) or ["none"]
        raise TaskError(
            f"town {town.name!r} has no parking of kind {list(knobs.placement)}"
            f" (it has: {', '.join(have)})"
        )
    _check_feasible(town, knobs)
    stem = name.rsplit("/", 1)[-1].removesuffix(".json").removesuffix(".xodr")
    out = []
    for i in range(int(n)):
        rng = stream(int(seed), f"task/{difficulty}/{i}")
        failures: dict[str, int] = {}
        for _ in range(MAX_ATTEMPTS):
            task = _draw(idx, rng, knobs, placements, failures)
            if task is not None:
                break
        else:
            worst = max(failures, key=failures.get) if failures else "no start"
            raise TaskError(
                f"task {i} of {n} on town {town.name!r}: no draw met the knobs in"
                f" {MAX_ATTEMPTS} tries (most often failed: {worst}; {failures});"
                " relax the knobs or use a larger town"
            )
        start, target, kind_name, placement, distractors, props = task
        uav_start = (start[0], start[1], float(knobs.uav_altitude), 0.0)
        out.append(
            Scenario(
                id=f"{stem}_{i + 1:03d}",
                suite=name,
                town=town_spec,
                ugv_start=tuple(float(v) for v in start),
                uav_start=uav_start,
                goal=(target.x, target.y, GOAL_Z),
                target=target,
                distractors=distractors,
                time_budget=float(knobs.time_budget),
                success_radius=float(knobs.success_radius),
                instruction=write_instruction(
                    town, target, kind_name, stream(int(seed), f"instruction/{i}"), placement
                ),
                seed=int(seed),
                properties={"difficulty": difficulty, "placement": placement, **props},
            )
        )
    return out


def _check_feasible(town: Town, knobs: TaskKnobs) -> None:
    """Fail at once on knobs no town of this size can meet."""
    x0, y0, x1, y1 = town.bounds
    diagonal = math.hypot(x1 - x0, y1 - y0)
    if knobs.straight_distance and knobs.straight_distance[0] > diagonal:
        raise TaskError(
            f"straight_distance {knobs.straight_distance}: town {town.name!r} is only"
            f" {diagonal:.0f} m across"
        )
    total = sum(w for _, _, w in town.graph.edges)
    if knobs.road_distance and knobs.road_distance[0] > total:
        raise TaskError(
            f"road_distance {knobs.road_distance}: longer than the whole road network of"
            f" town {town.name!r} ({total:.0f} m)"
        )


def _draw(idx: _TownIndex, rng, knobs: TaskKnobs, placements: list[str], failures: dict):
    """One attempt at a task; None (and a failure count) if a knob is not met."""

    def fail(why: str):
        failures[why] = failures.get(why, 0) + 1

    town = idx.town
    sx, sy, syaw = idx.starts[int(rng.integers(len(idx.starts)))]
    start = (float(sx), float(sy), float(wrap_angle(syaw)))
    occupancy = Occupancy(town)
    ugv = make_vehicle((sx, sy), syaw, (4.8, 2.0, 1.6), "white", "car", "ugv")
    if not occupancy.is_free(ugv, 1.0):  # parked dressing in the way of the start
        return fail("start blocked")
    color = str(rng.choice(list(TRUCK_COLORS)))
    kind_name = str(rng.choice(list(TRUCK_KINDS)))
    length, width, height = TRUCK_KINDS[kind_name]
    centres, nodes = idx.centres(length, width)
    limit = knobs.road_distance[1] if knobs.road_distance else math.inf
    dist = distances_from(town.graph, (sx, sy), limit=limit + 20.0)
    road = dist[nodes] + np.hypot(*(centres - town.graph.nodes[nodes]).T)
    straight = np.hypot(centres[:, 0] - sx, centres[:, 1] - sy)
    ok = np.isfinite(road) & (straight > 15.0)
    if knobs.road_distance:
        ok &= (road >= knobs.road_distance[0]) & (road <= knobs.road_distance[1])
    if knobs.straight_distance:
        ok &= (straight >= knobs.straight_distance[0]) & (straight <= knobs.straight_distance[1])
    if len(placements) == 1:
        placement = placements[int(rng.integers(1))]
    else:
        placement = "lot" if rng.random() < knobs.lot_share else "kerb"
    ok &= idx.slots.kind == placement
    cand = np.nonzero(ok)[0]
    if not len(cand):
        return fail("road/straight distance")
    uav_start = (sx, sy, float(knobs.uav_altitude), 0.0)
    target = None
    for j in rng.permutation(cand)[:24]:
        yaw = float(idx.slots.yaw[j])
        if placement == "kerb" and rng.random() < 0.5 and knobs.in_view is None:
            yaw = float(wrap_angle(yaw + math.pi))  # either way along the kerb
        truck = make_vehicle(centres[j], yaw, (length, width, height), color, "truck", "target")
        if not occupancy.is_free(truck, 0.5):
            fail("target spot taken")
            continue
        if knobs.in_view is not None and in_start_view(truck, uav_start) is not knobs.in_view:
            fail("in view")
            continue
        occ, canopy, shadow = occlusion_of(town, truck)
        if knobs.occlusion is not None and occ not in knobs.occlusion:
            fail("occlusion")
            continue
        target, slot = truck, j
        break
    if target is None:
        return None
    occupancy.add(target)
    distractors = _distractors(idx, rng, knobs, target, kind_name, start, occupancy)
    if distractors is None:
        return fail("distractors")
    exact, _ = town.shortest_drivable_path(start[:2], (target.x, target.y))
    if not math.isfinite(exact) or not _in(exact, knobs.road_distance):
        return fail("reachable by road")
    on_shoulder = placement == "kerb" and idx.slots.on_shoulder(slot, width)
    props = {
        "road_distance": round(float(exact), 2),
        "straight_distance": round(float(straight[slot]), 2),
        "in_view": in_start_view(target, uav_start),
        "occlusion": occ,
        "canopy_cover": round(canopy, 3),
        "shadow_cover": round(shadow, 3),
        "same_color": sum(d.kind == "truck" and d.color_name == color for d in distractors),
        "same_kind": sum(_kind_name(d) == kind_name for d in distractors),
    }
    return (
        start,
        target,
        kind_name,
        "shoulder" if on_shoulder else placement,
        distractors,
        props,
    )


def _distractors(idx, rng, knobs: TaskKnobs, target: Vehicle, kind_name: str, start, occupancy):
    """Trucks and cars around the target; None if a same-colour/kind count is not met."""
    colors = [c for c in TRUCK_COLORS if c != target.color_name]
    kinds = [k for k in TRUCK_KINDS if k != kind_name]
    want = []  # (kind, colour, kind name, distance range, required)
    for _ in range(_count(rng, knobs.same_color)):
        want.append(
            ("truck", target.color_name, str(rng.choice(kinds)), knobs.confuser_distance, True)
        )
    for _ in range(_count(rng, knobs.same_kind)):
        want.append(("truck", str(rng.choice(colors)), kind_name, knobs.confuser_distance, True))
    for _ in range(_count(rng, knobs.other_trucks)):
        want.append(
            (
                "truck",
                str(rng.choice(colors)),
                str(rng.choice(kinds)),
                knobs.distractor_distance,
                False,
            )
        )
    for _ in range(_count(rng, knobs.cars)):
        want.append(
            ("car", str(rng.choice(list(CAR_COLORS))), None, knobs.distractor_distance, False)
        )
    out: list[Vehicle] = []
    for kind, color, truck_kind, (lo, hi), required in want:
        if kind == "truck":
            length, width, height = TRUCK_KINDS[truck_kind]
        else:
            length = round(float(rng.uniform(4.0, 4.8)), 2)
            width = round(float(rng.uniform(1.75, 1.9)), 2)
            height = 1.5
        centres, _ = idx.centres(length, width)
        d = np.hypot(centres[:, 0] - target.x, centres[:, 1] - target.y)
        cand = np.nonzero((d >= lo) & (d <= hi))[0]
        placed = None
        for j in rng.permutation(cand)[:40]:
            yaw = float(idx.slots.yaw[j])
            if idx.slots.kind[j] == "kerb" and rng.random() < 0.3:
                yaw = float(wrap_angle(yaw + math.pi))
            v = make_vehicle(
                centres[j], yaw, (length, width, height), color, kind, f"{kind}{len(out)}"
            )
            if math.hypot(v.x - start[0], v.y - start[1]) < START_CLEARANCE + length / 2:
                continue
            if occupancy.is_free(v, 0.8):
                placed = v
                break
        if placed is None:
            if required:
                return None
            continue
        occupancy.add(placed)
        out.append(placed)
    return out
