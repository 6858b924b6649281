"""Scenarios (one episode's task) and suites (lists of them).

A :class:`Scenario` fixes everything an episode needs: the town, the UGV's start pose,
the UAV's start, the target truck, the distractors dressed around it, the time budget,
the success radius and the instruction. It round-trips through JSON, so a suite can be
written out, edited and loaded back.

Suites:
- ``"town10hd"``: the 50 published AGC-VLN start/goal pairs on Town10HD (coordinates
  only; converted from CARLA's frame), dressed here with seeded distractors and given
  this project's own instructions.
- ``"procedural:SEED"``: random pairs on a generated town.
- a path to an ``.xodr`` file: random pairs on that road network.
- a path to a suite ``.json`` (as written by :func:`save_suite`).

Random pairs are drawn as the published suite was: start and goal on driving lanes,
40-60 m apart in a straight line.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from agc_env.frames import compass, world_to_carla, wrap_angle
from agc_env.town import Town, Vehicle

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

DEFAULT_UAV_ALTITUDE = 60.0
GOAL_Z = 0.6  # the published goals' z in CARLA (the truck's spawn height)


class SuiteError(ValueError):
    """A suite name, file or episode index is invalid."""


@dataclass
class Scenario:
    """One episode's task. Poses are in the world frame (x east, y north, yaw CCW).

    Attributes:
        id: unique within its suite, e.g. ``"town10hd_001"``.
        suite: the suite's name.
        town: what :func:`agc_env.town.load_town` takes (``"town10hd"``,
            ``"procedural:7"`` or an ``.xodr`` path).
        ugv_start: ``(x, y, yaw)``.
        uav_start: ``(x, y, z, yaw)``; by default 60 m above the UGV start, yaw 0.
        goal: the target's coordinate ``(x, y, z)``.
        target: the target truck, centred on the goal.
        distractors: other trucks (some of the target's colour) and parked cars.
        time_budget: T_max, seconds.
        success_radius: eps, metres.
        instruction: the text describing the target.
        seed: the seed the dressing was drawn with.
    """

    id: str
    suite: str
    town: str
    ugv_start: tuple[float, float, float]
    uav_start: tuple[float, float, float, float]
    goal: tuple[float, float, float]
    target: Vehicle
    distractors: list[Vehicle] = field(default_factory=list)
    time_budget: float = 180.0
    success_radius: float = 5.0
    instruction: str = ""
    seed: int = 0

    @property
    def vehicles(self) -> list[Vehicle]:
        """The target and every distractor."""
        return [self.target, *self.distractors]

    @property
    def uav_start_carla(self) -> tuple[float, float, float, float]:
        x, y, z = world_to_carla(self.uav_start[:3])
        return (float(x), float(y), float(z), float(-self.uav_start[3]))

    def with_uav_altitude(self, altitude: float) -> Scenario:
        """A copy whose UAV starts ``altitude`` metres above the UGV start."""
        x, y, _ = self.ugv_start
        return dataclasses.replace(self, uav_start=(x, y, float(altitude), self.uav_start[3]))

    def facts(self) -> dict[str, Any]:
        """The episode facts an agent may know (what the env puts in ``infos``)."""
        return {
            "id": self.id,
            "suite": self.suite,
            "town": self.town,
            "goal": list(self.goal),
            "target": f"{self.target.color_name} {self.target.kind}",
            "ugv_start": list(self.ugv_start),
            "uav_start": list(self.uav_start),
            "uav_start_carla": list(self.uav_start_carla),
            "time_budget": self.time_budget,
            "success_radius": self.success_radius,
            "seed": self.seed,
        }

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["target"] = _vehicle_to_dict(self.target)
        d["distractors"] = [_vehicle_to_dict(v) for v in self.distractors]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scenario:
        try:
            return cls(
                id=str(d["id"]),
                suite=str(d.get("suite", "")),
                town=str(d["town"]),
                ugv_start=tuple(float(v) for v in d["ugv_start"]),
                uav_start=tuple(float(v) for v in d["uav_start"]),
                goal=tuple(float(v) for v in d["goal"]),
                target=_vehicle_from_dict(d["target"]),
                distractors=[_vehicle_from_dict(v) for v in d.get("distractors", [])],
                time_budget=float(d.get("time_budget", 180.0)),
                success_radius=float(d.get("success_radius", 5.0)),
                instruction=str(d.get("instruction", "")),
                seed=int(d.get("seed", 0)),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise SuiteError(f"invalid scenario {d.get('id', '?')!r}: {e!r}") from None

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> Scenario:
        return cls.from_dict(json.loads(text))


def _vehicle_to_dict(v: Vehicle) -> dict[str, Any]:
    d = dataclasses.asdict(v)
    d["color"] = list(v.color)
    return d


def _vehicle_from_dict(d: dict[str, Any]) -> Vehicle:
    d = dict(d)
    d["color"] = tuple(int(c) for c in d["color"])
    return Vehicle(**d)


# -- lane geometry used for dressing --------------------------------------------------------


@functools.lru_cache(maxsize=8)
def _lane_segments(town: Town) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All driving-lane centreline segments: starts (N, 2), ends (N, 2), widths (N,)."""
    starts, ends, widths = [], [], []
    for lane in town.centerlines:
        p = lane.points
        if len(p) < 2:
            continue
        starts.append(p[:-1])
        ends.append(p[1:])
        widths.append(np.full(len(p) - 1, lane.width))
    return np.concatenate(starts), np.concatenate(ends), np.concatenate(widths)


def lane_heading_at(town: Town, x: float, y: float) -> tuple[float, float]:
    """Heading (rad) of the nearest lane centreline at (x, y), and the distance to it."""
    a, b, _ = _lane_segments(town)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", [x, y] - a, ab) / np.maximum((ab**2).sum(1), 1e-9), 0, 1)
    proj = a + ab * t[:, None]
    d = np.hypot(proj[:, 0] - x, proj[:, 1] - y)
    i = int(np.argmin(d))
    return float(math.atan2(ab[i, 1], ab[i, 0])), float(d[i])


def _in_junction(town: Town, x: float, y: float) -> bool:
    import cv2

    return any(
        len(j) >= 3 and cv2.pointPolygonTest(j.astype(np.float32), (float(x), float(y)), False) >= 0
        for j in town.junctions
    )


def _free(v: Vehicle, placed: list[Vehicle], clearance: float) -> bool:
    r = v.length / 2 + clearance
    return all(math.hypot(v.x - o.x, v.y - o.y) > r + o.length / 2 for o in placed)


# -- dressing -------------------------------------------------------------------------------


def make_target(rng: np.random.Generator, goal, heading: float) -> tuple[Vehicle, str]:
    """The target truck at ``goal`` along ``heading``; returns it and its kind's name."""
    color_name = str(rng.choice(list(TRUCK_COLORS)))
    kind_name = str(rng.choice(list(TRUCK_KINDS)))
    length, width, height = TRUCK_KINDS[kind_name]
    yaw = heading + (math.pi if rng.random() < 0.5 else 0.0)
    truck = Vehicle(
        x=float(goal[0]),
        y=float(goal[1]),
        yaw=float(wrap_angle(yaw)),
        length=length,
        width=width,
        height=height,
        color=TRUCK_COLORS[color_name],
        color_name=color_name,
        kind="truck",
        id="target",
    )
    return truck, kind_name


def dress_scene(
    town: Town,
    rng: np.random.Generator,
    target: Vehicle,
    keep_clear: list[tuple[float, float]],
    n_trucks: tuple[int, int] = (2, 4),
    n_cars: tuple[int, int] = (4, 8),
    same_color_prob: float = 0.6,
    radius: tuple[float, float] = (12.0, 60.0),
) -> list[Vehicle]:
    """Distractor trucks and parked cars near the target, on the kerb side of lanes.

    With probability ``same_color_prob`` one distractor truck has the target's colour
    (so mis-anchoring is possible, as in the paper). Vehicles stay out of junctions, off
    the target, and ``keep_clear`` points (the UGV start) get 8 m of room.
    """
    a, b, w = _lane_segments(town)
    placed: list[Vehicle] = [target]
    out: list[Vehicle] = []
    n_t = int(rng.integers(n_trucks[0], n_trucks[1] + 1))
    n_c = int(rng.integers(n_cars[0], n_cars[1] + 1))
    colors = list(TRUCK_COLORS)
    want = []
    for i in range(n_t):
        if i == 0 and rng.random() < same_color_prob:
            c = target.color_name
        else:
            c = str(rng.choice([c for c in colors if c != target.color_name]))
        want.append(("truck", c))
    for _ in range(n_c):
        want.append(("car", str(rng.choice(list(CAR_COLORS)))))
    for kind, color_name in want:
        for _attempt in range(60):
            ang = rng.uniform(0, 2 * math.pi)
            r = rng.uniform(*radius)
            px, py = target.x + r * math.cos(ang), target.y + r * math.sin(ang)
            ab = b - a
            t = np.clip(
                np.einsum("ij,ij->i", [px, py] - a, ab) / np.maximum((ab**2).sum(1), 1e-9), 0, 1
            )
            proj = a + ab * t[:, None]
            i = int(np.argmin(np.hypot(proj[:, 0] - px, proj[:, 1] - py)))
            heading = math.atan2(ab[i, 1], ab[i, 0])
            # Shift to the kerb side of the lane: right of the travel direction.
            side = (math.sin(heading), -math.cos(heading))
            offset = max(0.0, w[i] / 2 - 1.2)
            cx, cy = proj[i, 0] + side[0] * offset, proj[i, 1] + side[1] * offset
            if kind == "truck":
                length, width, height = TRUCK_KINDS[str(rng.choice(list(TRUCK_KINDS)))]
                color = TRUCK_COLORS[color_name]
            else:
                length, width, height = (
                    float(rng.uniform(4.0, 4.8)),
                    float(rng.uniform(1.75, 1.9)),
                    1.5,
                )
                color = CAR_COLORS[color_name]
            v = Vehicle(
                x=float(cx),
                y=float(cy),
                yaw=float(heading),
                length=length,
                width=width,
                height=height,
                color=color,
                color_name=color_name,
                kind=kind,
                id=f"{kind}{len(out)}",
            )
            if not town.is_drivable(cx, cy) or _in_junction(town, cx, cy):
                continue
            if not _free(v, placed, 2.0):
                continue
            if any(math.hypot(cx - kx, cy - ky) < 8.0 + length / 2 for kx, ky in keep_clear):
                continue
            placed.append(v)
            out.append(v)
            break
    return out


# -- instructions ---------------------------------------------------------------------------

_TEMPLATES = (
    "Find the {color} {kind} parked {where}.",
    "Go to the {color} {kind}; it is parked {where}.",
    "The target is a {color} {kind} standing {where}. Reach it.",
    "Navigate to the {color} {kind} {where}.",
    "Locate the {color} {kind} that is parked {where} and get close to it.",
)


def write_instruction(town: Town, target: Vehicle, kind_name: str, rng) -> str:
    """This project's instruction for a target: colour, kind and a landmark."""
    where = "on the street"
    if town.landmarks:
        d = [math.hypot(lm.x - target.x, lm.y - target.y) for lm in town.landmarks]
        lm = town.landmarks[int(np.argmin(d))]
        dist = min(d)
        if dist < 12:
            where = f"at {lm.description}"
        else:
            side = compass(target.x - lm.x, target.y - lm.y)
            where = f"about {int(round(dist / 5.0) * 5)} m {side} of {lm.description}"
    template = _TEMPLATES[int(rng.integers(len(_TEMPLATES)))]
    return template.format(color=target.color_name, kind=kind_name, where=where)


# -- suites ---------------------------------------------------------------------------------


def build_scenario(
    town: Town,
    *,
    id: str,
    suite: str,
    town_spec: str,
    ugv_start: tuple[float, float, float],
    goal: tuple[float, float, float],
    seed: int,
    time_budget: float = 180.0,
    success_radius: float = 5.0,
    uav_altitude: float = DEFAULT_UAV_ALTITUDE,
) -> Scenario:
    """Dress a start/goal pair into a full scenario, deterministically from ``seed``."""
    rng = np.random.default_rng(seed)
    heading, _ = lane_heading_at(town, goal[0], goal[1])
    target, kind_name = make_target(rng, goal, heading)
    distractors = dress_scene(town, rng, target, keep_clear=[ugv_start[:2]])
    return Scenario(
        id=id,
        suite=suite,
        town=town_spec,
        ugv_start=tuple(float(v) for v in ugv_start),
        uav_start=(float(ugv_start[0]), float(ugv_start[1]), float(uav_altitude), 0.0),
        goal=tuple(float(v) for v in goal),
        target=target,
        distractors=distractors,
        time_budget=time_budget,
        success_radius=success_radius,
        instruction=write_instruction(town, target, kind_name, rng),
        seed=seed,
    )


def _town10hd_suite() -> list[Scenario]:
    from agc_env.town import load_town

    spec = json.loads(
        resources.files("agc_env").joinpath("data/suites/town10hd.json").read_text("utf-8")
    )
    town = load_town(spec["town"])
    return [
        build_scenario(
            town,
            id=p["id"],
            suite="town10hd",
            town_spec=spec["town"],
            ugv_start=tuple(p["ugv_start"]),
            goal=tuple(p["goal"]),
            seed=1000 + i,
            time_budget=spec["time_budget"],
            success_radius=spec["success_radius"],
            uav_altitude=spec["uav_altitude"],
        )
        for i, p in enumerate(spec["pairs"])
    ]


def random_pairs(
    town: Town,
    n: int,
    seed: int,
    min_dist: float = 40.0,
    max_dist: float = 60.0,
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """``n`` (start pose, goal) pairs on driving lanes, ``min_dist``-``max_dist`` apart.

    Points are sampled on lane centrelines outside junctions; the start faces along
    its lane. Raises :class:`SuiteError` if the town has too few lanes to draw from.
    """
    rng = np.random.default_rng(seed)
    a, b, _ = _lane_segments(town)
    if len(a) == 0:
        raise SuiteError(f"town {town.name!r} has no driving lanes")
    seg_len = np.hypot(*(b - a).T)
    prob = seg_len / seg_len.sum()

    def sample():
        i = int(rng.choice(len(a), p=prob))
        t = rng.random()
        p = a[i] + (b[i] - a[i]) * t
        return float(p[0]), float(p[1]), float(math.atan2(*(b[i] - a[i])[::-1]))

    pairs = []
    for _ in range(n * 400):
        if len(pairs) == n:
            break
        sx, sy, syaw = sample()
        gx, gy, _ = sample()
        if not (min_dist <= math.hypot(gx - sx, gy - sy) <= max_dist):
            continue
        if _in_junction(town, sx, sy) or _in_junction(town, gx, gy):
            continue
        if rng.random() < 0.5:
            syaw = float(wrap_angle(syaw + math.pi))
        pairs.append(((sx, sy, syaw), (gx, gy, GOAL_Z)))
    if len(pairs) < n:
        raise SuiteError(
            f"could only draw {len(pairs)} of {n} start/goal pairs {min_dist}-{max_dist} m apart"
            f" on town {town.name!r}"
        )
    return pairs


def make_suite(
    town_spec: str, n: int = 50, seed: int = 0, name: str | None = None
) -> list[Scenario]:
    """A suite of ``n`` random scenarios on any town ``load_town`` accepts."""
    from agc_env.town import load_town

    town = load_town(town_spec)
    name = name or town_spec
    return [
        build_scenario(
            town,
            id=f"{Path(name).stem if name.endswith('.xodr') else name}_{i:03d}",
            suite=name,
            town_spec=town_spec,
            ugv_start=start,
            goal=goal,
            seed=seed * 100_003 + i,
        )
        for i, (start, goal) in enumerate(random_pairs(town, n, seed))
    ]


@functools.lru_cache(maxsize=16)
def _cached_suite(name: str) -> tuple[Scenario, ...]:
    low = name.lower()
    if low == "town10hd":
        return tuple(_town10hd_suite())
    if low.startswith("procedural"):
        _, _, seed = name.partition(":")
        try:
            s = int(seed or 0)
        except ValueError:
            raise SuiteError(f"bad procedural suite {name!r}: expected 'procedural:SEED'") from None
        return tuple(make_suite(f"procedural:{s}", n=50, seed=s, name=f"procedural:{s}"))
    path = Path(name)
    if path.suffix.lower() == ".xodr":
        if not path.is_file():
            raise SuiteError(f"no OpenDRIVE file at {name!r}")
        return tuple(make_suite(str(path), n=50, seed=0, name=path.stem))
    if path.suffix.lower() == ".json":
        if not path.is_file():
            raise SuiteError(f"no suite file at {name!r}")
        try:
            data = json.loads(path.read_text("utf-8"))
            return tuple(Scenario.from_dict(d) for d in data["scenarios"])
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise SuiteError(f"unreadable suite file {name!r}: {e}") from None
    raise SuiteError(
        f"unknown suite {name!r}: use 'town10hd', 'procedural:SEED', an .xodr path or a suite .json"
    )


def load_suite(name: str = "town10hd") -> list[Scenario]:
    """The scenarios of a suite (see the module docstring for accepted names)."""
    return list(_cached_suite(str(name)))


def get_scenario(suite: str, episode: int) -> Scenario:
    """Scenario ``episode`` (0-based index) of ``suite``."""
    scenarios = _cached_suite(str(suite))
    if not 0 <= int(episode) < len(scenarios):
        raise SuiteError(f"episode {episode} out of range: suite {suite!r} has {len(scenarios)}")
    return scenarios[int(episode)]


def save_suite(scenarios: list[Scenario], path: str | Path) -> None:
    """Write scenarios as a suite JSON that :func:`load_suite` reads back."""
    Path(path).write_text(
        json.dumps({"scenarios": [s.to_dict() for s in scenarios]}, indent=1), "utf-8"
    )
