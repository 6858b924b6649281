"""Per-episode records and their JSON-lines storage, resumable.

A run directory holds ``config.json`` (what was asked) and ``episodes.jsonl`` (one
:class:`EpisodeRecord` per finished episode, appended, flushed and fsynced line by line).
A record is identified by its key ``(method, suite, episode, run)``; rerunning into the
same directory skips keys that already have a successful record, so a killed run loses
at most the episodes that were in flight. Everything the summary shows is computed from
these lines alone.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SCHEMA_VERSION = 1
AGENTS = ("uav", "ugv")
RECORDS_FILE = "episodes.jsonl"
CONFIG_FILE = "config.json"

Key = tuple[str, str, int, int]


def _vlm_stats() -> dict[str, Any]:
    return {
        "calls": 0,
        "ok": 0,
        "failed": 0,
        "failures": {},
        "prompt_tokens": 0,
        "completion_tokens": 0,
        "cost_usd": 0.0,
        "latency_s": 0.0,
    }


@dataclass
class AgentOutcome:
    """What one agent did in an episode (ground truth from the simulator).

    Attributes:
        active: whether the method controls this agent (False: it idles, e.g. the UGV of
            a UAV-only baseline); inactive agents count for no metric.
        success: ever within the success radius (UAV in 3D, UGV in the plane).
        arrival_time: sim seconds of the first arrival, or None.
        final_distance: distance to the goal when the episode ended, metres.
        min_distance: the smallest distance over the episode.
        path_length: distance travelled over the whole episode (UAV in 3D).
        path_length_at_arrival: distance travelled up to the first arrival (for SPL).
        shortest_path: the reference length for SPL (UGV: shortest drivable path; UAV:
            straight 3D line from its start to the goal).
        collisions, collisions_by_kind: contact events.
        vlm: this agent's VLM call stats (:meth:`agc_agents.vlm.stats.CallStats.to_dict`:
            calls, ok, failed, failures by kind, tokens, cost, latency).
        trajectory: ``[t, x, y, z]`` world samples (about 1 Hz) for plots.
    """

    active: bool = True
    success: bool = False
    arrival_time: float | None = None
    final_distance: float = math.inf
    min_distance: float = math.inf
    path_length: float = 0.0
    path_length_at_arrival: float | None = None
    shortest_path: float | None = None
    collisions: int = 0
    collisions_by_kind: dict[str, int] = field(default_factory=dict)
    vlm: dict[str, Any] = field(default_factory=_vlm_stats)
    trajectory: list[list[float]] = field(default_factory=list)


@dataclass
class EpisodeRecord:
    """One episode of one method: identity, seed, config, outcome, logs, failure stage.

    ``method`` is the label the summary groups by (a method name such as ``"agc-vln"``
    or an ablation variant such as ``"agc-vln@altitude=30"``); ``team`` is the name given
    to :func:`agc_agents.make_team`. ``status`` is ``"ok"`` or ``"error"`` (the episode
    produced no result: ``error`` says why, ``error_kind`` is one of
    :data:`agc_agents.bench.errors.ERROR_KINDS`, and the record counts for no metric).
    """

    method: str
    suite: str
    episode: int
    run: int
    seed: int
    team: str = ""
    variant: dict[str, Any] = field(default_factory=dict)
    status: str = "ok"
    episode_id: str = ""
    config: dict[str, Any] = field(default_factory=dict)
    agents: dict[str, AgentOutcome] = field(default_factory=dict)
    success: bool = False
    first_arrival_agent: str | None = None
    first_arrival_time: float | None = None
    sim_time: float = 0.0
    steps: int = 0
    time_budget: float = 180.0
    success_radius: float = 5.0
    localisations: list[dict[str, Any]] = field(default_factory=list)
    planned_paths: list[dict[str, Any]] = field(default_factory=list)
    tracker_events: list[dict[str, Any]] = field(default_factory=list)
    failure_stage: str | None = None
    failure_detail: str = ""
    error: str | None = None
    error_kind: str | None = None
    version: int = SCHEMA_VERSION

    @property
    def key(self) -> Key:
        return (self.method, self.suite, int(self.episode), int(self.run))

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def active_agents(self) -> list[str]:
        return [a for a in AGENTS if a in self.agents and self.agents[a].active]

    def to_dict(self) -> dict[str, Any]:
        return jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EpisodeRecord:
        if not isinstance(d, dict) or not all(k in d for k in ("method", "suite", "episode")):
            raise ValueError("an episode record is an object with method, suite and episode")
        d = dict(d)
        agents = {}
        for name, a in (d.pop("agents", None) or {}).items():
            a = dict(a)
            for k in ("final_distance", "min_distance"):
                if a.get(k) is None:
                    a[k] = math.inf
            known = {f.name for f in dataclasses.fields(AgentOutcome)}
            agents[name] = AgentOutcome(**{k: v for k, v in a.items() if k in known})
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(agents=agents, **{k: v for k, v in d.items() if k in known})

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, allow_nan=False, separators=(",", ":"))

    @classmethod
    def from_json(cls, line: str) -> EpisodeRecord:
        return cls.from_dict(json.loads(line))


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy values made plain and non-finite floats made ``None``."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return jsonable(dataclasses.asdict(obj))
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


# -- storage --------------------------------------------------------------------------------


def _repair_tail(path: Path) -> None:
    """Cut a torn last line (a write interrupted by a kill) so appends start clean."""
    if not path.exists() or path.stat().st_size == 0:
        return
    with path.open("rb+") as f:
        f.seek(-1, os.SEEK_END)
        if f.read(1) == b"\n":
            return
        f.seek(0)
        cut = f.read().rfind(b"\n") + 1
        f.truncate(cut)


class RecordWriter:
    """Appends records to a JSON-lines file: one line per record, flushed and fsynced."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        _repair_tail(self.path)
        self._f = self.path.open("a", encoding="utf-8")

    def write(self, record: EpisodeRecord) -> None:
        self._f.write(record.to_json() + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self) -> RecordWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class CorruptRecordWarning(UserWarning):
    """A line of a records file is not a record; it was skipped."""


def iter_records(path: str | os.PathLike) -> Iterator[EpisodeRecord]:
    """The records of a JSON-lines file in file order.

    A torn last line (a write cut by a kill) is skipped silently; any other line that is
    not a record is skipped with a :class:`CorruptRecordWarning` naming the file and line.
    """
    path = Path(path)
    if not path.exists():
        return
    with path.open(encoding="utf-8", errors="replace") as f:
        lines = f.read().split("\n")
    # the last element is "" after a final newline, or a torn fragment: never a record
    for number, line in enumerate(lines[:-1], start=1):
        if not line.strip():
            continue
        try:
            record = EpisodeRecord.from_json(line)
            record.key  # noqa: B018 - the key's fields must be numbers
        except (ValueError, TypeError, AttributeError) as e:
            warnings.warn(
                f"{path}:{number}: not an episode record ({type(e).__name__}: "
                f"{str(e)[:120]}); line skipped",
                CorruptRecordWarning,
                stacklevel=2,
            )
            continue
        yield record


def latest(records: Iterable[EpisodeRecord]) -> list[EpisodeRecord]:
    """One record per key: the last successful one, else the last error; file order."""
    best: dict[Key, EpisodeRecord] = {}
    for r in records:
        old = best.get(r.key)
        if old is None or r.ok or not old.ok:
            best[r.key] = r
    return list(best.values())


def read_records(path: str | os.PathLike) -> list[EpisodeRecord]:
    """The deduplicated records of a file or of a run directory (see :func:`latest`)."""
    path = Path(path)
    if path.is_dir():
        path = path / RECORDS_FILE
    return latest(iter_records(path))


class ProtocolMismatch(ValueError):
    """A run directory holds records made under another protocol."""


def _diff(old: Any, new: Any, prefix: str) -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new), key=str):
            out += _diff(old.get(k), new.get(k), f"{prefix}.{k}" if prefix else str(k))
        return out
    return [] if old == new else [f"{prefix}: {old!r} -> {new!r}"]


class RunDir:
    """A run directory: ``config.json`` plus ``episodes.jsonl``.

    ``protocol`` is the part of the config that must match on resume (suite, seed, VLM,
    option overrides...): appending records made under another protocol would mix two
    experiments in one table, so :meth:`open` refuses it.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)

    @property
    def records_path(self) -> Path:
        return self.path / RECORDS_FILE

    @property
    def config_path(self) -> Path:
        return self.path / CONFIG_FILE

    def read_config(self) -> dict[str, Any] | None:
        if not self.config_path.exists():
            return None
        return json.loads(self.config_path.read_text(encoding="utf-8"))

    def open(self, config: dict[str, Any], protocol_keys: Iterable[str] = ()) -> None:
        """Create the directory or check that ``config`` matches the stored one.

        Keys in ``protocol_keys`` must be equal; the others (methods, episodes, runs,
        workers...) may grow between invocations, and the stored config is updated to
        the union of ``methods``.
        """
        self.path.mkdir(parents=True, exist_ok=True)
        config = jsonable(config)
        old = self.read_config()
        if old is not None:
            diff = [d for k in protocol_keys for d in _diff(old.get(k), config.get(k), k)]
            if diff:
                detail = ", ".join(diff)
                raise ProtocolMismatch(
                    f"{self.path} holds a run with another protocol ({detail}); use another --out"
                )
            methods = list(old.get("methods", []))
            methods += [m for m in config.get("methods", []) if m not in methods]
            config = {**old, **config, "methods": methods}
        tmp = self.config_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(config, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        os.replace(tmp, self.config_path)

    def records(self) -> list[EpisodeRecord]:
        return read_records(self.records_path)

    def done_keys(self) -> set[Key]:
        """Keys with a successful record (error records are retried on resume)."""
        return {r.key for r in self.records() if r.ok}

    def writer(self) -> RecordWriter:
        return RecordWriter(self.records_path)
