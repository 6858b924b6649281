"""Scenarios (one episode's task) and suites (lists of them).

A :class:`Scenario` fixes everything an episode needs: the town, the UGV's start pose,
the UAV's start, the target truck, the distractors dressed around it, the time budget,
the success radius and the instruction. It round-trips through JSON.

Suites (:func:`load_suite` names):

- a built-in suite, shipped as fixed JSON in ``agc_env/data/suites`` (see
  :func:`builtin_suites`): ``"town10hd"``, the 50 published AGC-VLN start/goal pairs
  on Town10HD (coordinates only, converted from CARLA's frame; dressing and instructions
  are this project's own), and generated ones such as ``"town10hd-hard"``;
- ``"procedural:SEED"`` or a path to an ``.xodr`` file: 50 ``easy`` tasks drawn on
  that town (seed ``SEED``, or 0);
- a path to a suite ``.json`` (as :func:`save_suite` writes it).

Suite files are portable: a town is named by its built-in name or procedural spec, or
by a path relative to the suite file plus the file's SHA-256, which loading checks. A
suite file's ``traffic`` field (:class:`SuiteTraffic`; optional, files without it load as
before) is the traffic density its episodes run with unless the env config sets
``traffic.density``, ``traffic.cars`` or ``traffic.pedestrians``.
:func:`make_suite` draws new suites with the task generator (:mod:`agc_env.tasks`).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from agc_env.frames import world_to_carla
from agc_env.tasks import (
    CAR_COLORS,
    TRUCK_COLORS,
    TRUCK_KINDS,
    TaskError,
    TaskKnobs,
    knobs_for,
    make_vehicle,
    write_instruction,
)
from agc_env.town import Town, Vehicle

__all__ = [
    "CAR_COLORS",
    "TRUCK_COLORS",
    "TRUCK_KINDS",
    "Scenario",
    "SuiteError",
    "SuiteTraffic",
    "builtin_suites",
    "dress_scene",
    "get_scenario",
    "lane_heading_at",
    "load_suite",
    "make_suite",
    "make_target",
    "save_suite",
    "write_instruction",
]

SUITE_FORMAT = "agc-vln-suite/2"


class SuiteError(ValueError):
    """A suite name, file or episode index is invalid."""


@dataclass(frozen=True)
class SuiteTraffic:
    """The traffic a suite's episodes run with: a density of
    :data:`agc_env.config.TRAFFIC_DENSITIES` (counts from the town's lane length and
    sidewalk area) and optionally fixed counts of moving cars and pedestrians. The env
    uses it wherever its config leaves ``traffic.density`` / ``cars`` / ``pedestrians``
    unset (see :func:`agc_env.traffic.episode_traffic`)."""

    density: str = "moderate"
    cars: int | None = None
    pedestrians: int | None = None

    def __post_init__(self):
        from agc_env.config import ConfigError, TrafficConfig

        try:  # the env's own checks, with the suite's words
            TrafficConfig(density=self.density, cars=self.cars, pedestrians=self.pedestrians)
        except ConfigError as e:
            raise SuiteError(f"bad suite traffic: {e}") from None

    def to_dict(self) -> dict[str, Any]:
        """The suite file's ``traffic`` field (unset counts left out)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    @classmethod
    def from_dict(cls, d: Any) -> SuiteTraffic:
        if not isinstance(d, dict) or set(d) - {"density", "cars", "pedestrians"}:
            raise SuiteError(
                f"bad suite traffic {d!r}: want an object with 'density' and optionally"
                " 'cars', 'pedestrians'"
            )
        return cls(**d)

    @classmethod
    def parse(cls, text: str) -> SuiteTraffic:
        """From a command line: a density name (``light``), ``N`` (N cars and N
        pedestrians) or ``CARS,PEDESTRIANS``."""
        from agc_env.config import TRAFFIC_DENSITIES

        t = str(text).strip().lower()
        if t in TRAFFIC_DENSITIES:
            return cls(t)
        parts = [p.strip() for p in t.split(",")]
        if len(parts) in (1, 2) and all(p.isdigit() for p in parts):
            cars, peds = int(parts[0]), int(parts[-1])
            return cls("moderate", cars, peds)
        raise SuiteError(
            f"bad traffic {text!r}: use a density ({', '.join(TRAFFIC_DENSITIES)}), N for N"
            " cars and N pedestrians, or CARS,PEDESTRIANS"
        )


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
        seed: the seed the task was drawn with.
        properties: what the generator measured about the task (road distance, target
            in view, distractor counts, occlusion, ...; see :func:`agc_env.tasks.measure_task`).
        traffic: the suite's traffic density (None: the env config's, "moderate" by
            default); a suite file holds it once for all its scenarios.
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
    properties: dict[str, Any] = field(default_factory=dict)
    traffic: SuiteTraffic | None = None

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
        if self.traffic is None:
            del d["traffic"]  # (the dict of a scenario without it is as before)
        else:
            d["traffic"] = self.traffic.to_dict()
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
                properties=dict(d.get("properties") or {}),
                traffic=(
                    SuiteTraffic.from_dict(d["traffic"]) if d.get("traffic") is not None else None
                ),
            )
        except SuiteError as e:
            raise SuiteError(f"invalid scenario {d.get('id', '?')!r}: {e}") from None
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
    yaw = heading + (math.pi if rng.random() < 0.5 else 0.0)
    truck = make_vehicle(goal, yaw, TRUCK_KINDS[kind_name], color_name, "truck", "target")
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


# -- suites ---------------------------------------------------------------------------------


def town_spec_of(town: Town) -> str:
    """What :func:`agc_env.town.load_town` takes to load ``town`` again."""
    from agc_env.town.loader import PACKAGED

    src = town.source or town.name
    for name, filename in PACKAGED.items():
        if src == f"agc_env/data/{filename}":
            return name
    return src


def make_suite(
    town: str | os.PathLike | Town,
    n: int = 50,
    seed: int = 0,
    difficulty: str = "easy",
    *,
    name: str | None = None,
    knobs: TaskKnobs | None = None,
    traffic: SuiteTraffic | str | None = None,
    **overrides: Any,
) -> list[Scenario]:
    """``n`` generated tasks on ``town`` (a :func:`~agc_env.town.load_town` spec or a
    loaded town), drawn from ``seed`` with the ``difficulty`` preset
    (:data:`agc_env.tasks.DIFFICULTIES`) and any knob ``overrides``
    (:class:`agc_env.tasks.TaskKnobs` field names), or with ``knobs`` given in full.
    ``traffic`` (a :class:`SuiteTraffic` or what :meth:`SuiteTraffic.parse` reads) is the
    suite's traffic density; it draws nothing, so the tasks are the same without it.

    Raises :class:`SuiteError` if the town cannot be loaded or the knobs not met.
    """
    from agc_env.tasks import DIFFICULTIES, generate_tasks
    from agc_env.town import TownLoadError, load_town

    if int(n) < 1:
        raise SuiteError(f"a suite needs at least 1 task, got n={n}")
    if isinstance(traffic, str):
        traffic = SuiteTraffic.parse(traffic)
    try:
        if isinstance(town, Town):
            spec, loaded = town_spec_of(town), town
        else:
            spec = os.fspath(town)
            if os.path.isfile(spec):
                spec = str(Path(spec).resolve())
            loaded = load_town(spec)
        if knobs is None:
            knobs = knobs_for(difficulty, **overrides)
        elif overrides:
            knobs = TaskKnobs.from_dict({**knobs.to_dict(), **overrides})
        label = name or (Path(spec).stem if spec.lower().endswith(".xodr") else spec)
        tasks = generate_tasks(
            loaded,
            town_spec=spec,
            n=int(n),
            seed=int(seed),
            knobs=knobs,
            name=label,
            difficulty=difficulty
            if knobs == DIFFICULTIES.get(difficulty)
            else f"{difficulty}+custom",
        )
        return [dataclasses.replace(t, traffic=traffic) for t in tasks]
    except (TaskError, TownLoadError) as exc:
        raise SuiteError(str(exc)) from exc


def _suites_dir() -> Path:
    try:
        d = Path(str(resources.files("agc_env").joinpath("data", "suites")))
        if d.is_dir():
            return d
    except (TypeError, OSError):
        pass
    return Path(__file__).resolve().parent / "data" / "suites"


def builtin_suites() -> dict[str, Path]:
    """The suites shipped with the package: name -> file."""
    return {p.stem: p for p in sorted(_suites_dir().glob("*.json"))}


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _is_builtin_town(spec: str) -> bool:
    from agc_env.town.loader import PACKAGED

    low = spec.strip().lower()
    return low in PACKAGED or low == "procedural" or low.startswith("procedural:")


@functools.lru_cache(maxsize=8)
def _packaged_hashes() -> dict[str, str]:
    """sha256 of each packaged map -> its built-in name."""
    from agc_env.town.loader import PACKAGED, packaged_path

    return {file_sha256(packaged_path(f)): name for name, f in PACKAGED.items()}


def save_suite(
    scenarios: list[Scenario],
    path: str | os.PathLike,
    *,
    name: str | None = None,
    description: str = "",
    generator: dict[str, Any] | None = None,
) -> None:
    """Write scenarios as a portable suite JSON that :func:`load_suite` reads back.

    Towns given by a file path are stored relative to the suite file with their SHA-256
    (a map identical to a packaged one is stored by its built-in name). The scenarios'
    traffic is stored once as the file's ``traffic`` field when they share it.
    """
    out = Path(path)
    towns: dict[str, dict[str, str]] = {}
    refs: dict[str, str] = {}
    for sc in scenarios:
        if sc.town in refs or _is_builtin_town(sc.town):
            continue
        file = Path(sc.town).expanduser()
        if not file.is_file():
            raise SuiteError(f"scenario {sc.id}: town {sc.town!r} is neither built in nor a file")
        digest = file_sha256(file)
        builtin = _packaged_hashes().get(digest)
        if builtin:
            refs[sc.town] = builtin
            continue
        key = file.stem
        while key in towns:
            key += "_"
        rel = os.path.relpath(file.resolve(), out.resolve().parent)
        towns[key] = {"path": Path(rel).as_posix(), "sha256": digest}
        refs[sc.town] = key
    shared = {sc.traffic for sc in scenarios}
    common = shared.pop() if len(shared) == 1 else None
    rows = []
    for sc in scenarios:
        row = {**sc.to_dict(), "town": refs.get(sc.town, sc.town)}
        if common is not None:
            del row["traffic"]  # the file's field holds it
        rows.append(row)
    data = {
        "format": SUITE_FORMAT,
        "name": name or (scenarios[0].suite if scenarios else out.stem),
        "description": description,
        "towns": towns,
        "generator": generator or {},
        **({"traffic": common.to_dict()} if common is not None else {}),
        "scenarios": rows,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n", "utf-8")
    os.replace(tmp, out)


def read_suite_file(path: str | os.PathLike) -> list[Scenario]:
    """The scenarios of a suite file, with each town resolved and its hash checked."""
    path = Path(path)
    try:
        data = json.loads(path.read_text("utf-8"))
    except (OSError, ValueError) as e:
        raise SuiteError(f"unreadable suite file {str(path)!r}: {e}") from None
    if not isinstance(data, dict) or not isinstance(data.get("scenarios"), list):
        raise SuiteError(f"unreadable suite file {str(path)!r}: no 'scenarios' list")
    resolved: dict[str, str] = {}
    for key, entry in (data.get("towns") or {}).items():
        try:
            file = (path.parent / entry["path"]).resolve()
            expected = str(entry["sha256"]).lower()
        except (KeyError, TypeError):
            raise SuiteError(f"suite file {path}: town {key!r} needs 'path' and 'sha256'") from None
        if not file.is_file():
            raise SuiteError(f"suite file {path}: town {key!r} not found at {file}")
        digest = file_sha256(file)
        if digest != expected:
            raise SuiteError(
                f"suite file {path}: town {key!r} at {file} has changed"
                f" (sha256 {digest[:12]}..., the suite was made on {expected[:12]}...)"
            )
        resolved[key] = str(file)
    traffic = None
    if data.get("traffic") is not None:
        try:
            traffic = SuiteTraffic.from_dict(data["traffic"])
        except SuiteError as e:
            raise SuiteError(f"suite file {path}: {e}") from None
    scenarios = []
    for d in data["scenarios"]:
        sc = Scenario.from_dict(d)
        if sc.traffic is None and traffic is not None:
            sc = dataclasses.replace(sc, traffic=traffic)
        town = resolved.get(sc.town, sc.town)
        if town == sc.town and not _is_builtin_town(town):
            raise SuiteError(
                f"suite file {path}: scenario {sc.id} names town {sc.town!r}, which is neither"
                " built in nor listed under 'towns'"
            )
        scenarios.append(dataclasses.replace(sc, town=town))
    return scenarios


@functools.lru_cache(maxsize=16)
def _cached_suite(name: str) -> tuple[Scenario, ...]:
    builtin = builtin_suites()
    low = name.strip().lower()
    if low in builtin:
        return tuple(read_suite_file(builtin[low]))
    if low.startswith("procedural"):
        seed = name.split(":")[1] if ":" in name else "0"
        try:
            s = int(seed or 0)
        except ValueError:
            raise SuiteError(
                f"bad procedural suite {name!r}: expected 'procedural:SEED[:COLSxROWS]'"
            ) from None
        return tuple(make_suite(name.strip(), n=50, seed=s, name=name.strip()))
    path = Path(name)
    if path.suffix.lower() == ".xodr":
        if not path.is_file():
            raise SuiteError(f"no OpenDRIVE file at {name!r}")
        return tuple(make_suite(str(path), n=50, seed=0, name=path.stem))
    raise SuiteError(
        f"unknown suite {name!r}: use one of {', '.join(builtin)}, 'procedural:SEED',"
        " an .xodr path or a suite .json"
    )


_FILE_SUITES: dict[str, tuple[tuple, tuple[Scenario, ...]]] = {}


def _stamp(paths) -> tuple:
    out = []
    for p in paths:
        try:
            st = os.stat(p)
            out.append((str(p), st.st_mtime_ns, st.st_size))
        except OSError:
            out.append((str(p), None, None))
    return tuple(out)


def _suite(name: str) -> tuple[Scenario, ...]:
    """A suite by name; suite files are re-read when they or their maps change."""
    name = str(name)
    if Path(name).suffix.lower() != ".json":
        return _cached_suite(name)
    path = Path(name).expanduser()
    if not path.is_file():
        raise SuiteError(f"no suite file at {name!r}")
    key = str(path.resolve())
    hit = _FILE_SUITES.get(key)
    if hit is not None and _stamp(p for p, _, _ in hit[0]) == hit[0]:
        return hit[1]
    scenarios = tuple(read_suite_file(path))
    maps = {s.town for s in scenarios if not _is_builtin_town(s.town)}
    _FILE_SUITES[key] = (_stamp([key, *sorted(maps)]), scenarios)
    return scenarios


def load_suite(name: str = "town10hd") -> list[Scenario]:
    """The scenarios of a suite (see the module docstring for accepted names)."""
    return list(_suite(name))


def get_scenario(suite: str, episode: int) -> Scenario:
    """Scenario ``episode`` (0-based index) of ``suite``."""
    scenarios = _suite(suite)
    if not 0 <= int(episode) < len(scenarios):
        raise SuiteError(f"episode {episode} out of range: suite {suite!r} has {len(scenarios)}")
    return scenarios[int(episode)]
