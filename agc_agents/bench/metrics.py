"""The results table's metrics, computed from episode records alone.

Definitions (docs/metrics.md has the long form):

- ``SR_UAV``, ``SR_UGV``: fraction of episodes in which that agent was ever within the
  success radius (UAV distance in 3D, UGV in the plane); ``None`` for an agent the method
  does not control.
- ``SR_joint``: fraction in which any controlled agent arrived (the union).
- ``SPL``: mean over episodes of ``S * l / max(p, l)`` for the agent that arrived first,
  with ``l`` its reference length (UGV: shortest drivable path from its start to the
  goal; UAV: the straight 3D line from its start to the goal) and ``p`` the path it
  travelled until it arrived; 0 for failed episodes. Arrival ties go to the agent with
  the higher ratio.
- ``NE``: the nearer controlled agent's final distance to the goal, mean +- std.
- ``CG = SR_joint - min(SR_UAV, SR_UGV)``; 0 for single-agent methods.
- ``time``: the first arrival's sim time, over jointly successful episodes, mean +- std.
- ``vlm_calls``: VLM queries per episode over all controlled agents, mean +- std.
- ``path_uav``, ``path_ugv``: distance travelled per episode, mean +- std; ``None``
  for an agent the method does not control.

Standard deviations are sample standard deviations (``ddof=1``), as the paper's scripts
compute them, over the method's *distinct draws*: a run whose outcome is identical to an
earlier run of the same episode (:func:`outcome_fingerprint`: trajectories, VLM use,
logs) is the same sample again and adds nothing to the spread, so it is counted once
there (``Stat.n`` is the number of distinct values behind the std); means and rates are
over all runs, as the protocol counts them. ``None`` with fewer than two values. The
summary counts distinct episodes and distinct draws and lists identical runs. Error
records count for nothing.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from agc_agents.bench.records import AGENTS, EpisodeRecord

SUMMARY_KEYS = (
    "episodes",
    "SR_UGV",
    "SR_UAV",
    "SR_joint",
    "SPL",
    "NE",
    "CG",
    "time",
    "vlm_calls",
    "path_uav",
    "path_ugv",
)
"""The keys of each method's entry in ``summary.json``, exactly these."""


@dataclass(frozen=True)
class Stat:
    """Mean and sample standard deviation of ``n`` values (``None`` where undefined)."""

    mean: float | None
    std: float | None
    n: int

    @classmethod
    def of(cls, values: Iterable[float]) -> Stat:
        xs = _finite(values)
        n = len(xs)
        if n == 0:
            return cls(None, None, 0)
        m = sum(xs) / n
        s = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1)) if n > 1 else None
        return cls(m, s, n)

    @classmethod
    def over_draws(cls, values: Iterable[float], distinct: Iterable[float]) -> Stat:
        """The mean of ``values`` (every run) with the std and ``n`` of ``distinct`` (the
        same quantity over the distinct draws only)."""
        mean = cls.of(values).mean
        spread = cls.of(distinct)
        return cls(mean, spread.std, spread.n)


def _finite(values: Iterable[float | None]) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(v)]


@dataclass
class MethodSummary:
    """One row of the results table (rates are fractions in [0, 1])."""

    method: str
    team: str
    variant: dict[str, Any]
    episodes: int
    errors: int
    agents: tuple[str, ...]
    SR_UGV: float | None
    SR_UAV: float | None
    SR_joint: float | None
    SPL: float | None
    SPL_UAV: float | None
    SPL_UGV: float | None
    NE: Stat
    CG: float | None
    time: Stat
    vlm_calls: Stat
    vlm_failures: Stat
    path_uav: Stat | None
    path_ugv: Stat | None
    collisions_ugv: Stat | None
    cost_usd: float
    tokens: int
    distinct_episodes: int = 0
    distinct_draws: int = 0
    identical_runs: list[dict[str, Any]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)
    collisions_by_kind: dict[str, dict[str, float]] = field(default_factory=dict)
    """Per controlled agent: contact events per episode (mean) by what was hit
    (``building``, ``vehicle`` for a parked one, ``traffic`` for a moving car,
    ``pedestrian``, ...; see :data:`agc_env.physics.car.COLLISION_KINDS`)."""

    def summary_row(self) -> dict[str, Any]:
        """The ``summary.json`` entry: exactly :data:`SUMMARY_KEYS`, plain numbers (means)."""
        row: dict[str, Any] = {}
        for k in SUMMARY_KEYS:
            v = getattr(self, k)
            row[k] = v.mean if isinstance(v, Stat) else v
        return row

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["agents"] = list(self.agents)
        return d


def agent_spl(record: EpisodeRecord, agent: str) -> float:
    """``S * l / max(p, l)`` for one agent of one record (0 if it never arrived)."""
    a = record.agents[agent]
    if not a.success:
        return 0.0
    ref = a.shortest_path
    travelled = a.path_length_at_arrival if a.path_length_at_arrival is not None else a.path_length
    if ref is None or not math.isfinite(ref):
        return 0.0
    if ref <= 0.0:
        return 1.0
    return ref / max(travelled, ref)


def first_arrival(record: EpisodeRecord) -> tuple[str | None, float | None]:
    """The controlled agent that arrived first and when (ties: the higher SPL term)."""
    arrived = [
        (a, record.agents[a].arrival_time)
        for a in record.active_agents()
        if record.agents[a].success and record.agents[a].arrival_time is not None
    ]
    if not arrived:
        return None, None
    agent, t = min(arrived, key=lambda at: (at[1], -agent_spl(record, at[0])))
    return agent, t


def joint_success(record: EpisodeRecord) -> bool:
    return any(record.agents[a].success for a in record.active_agents())


def episode_spl(record: EpisodeRecord) -> float:
    """The joint SPL term of one record: the first-arriving agent's, 0 if none arrived."""
    agent, _ = first_arrival(record)
    return 0.0 if agent is None else agent_spl(record, agent)


def episode_ne(record: EpisodeRecord) -> float | None:
    """The nearer controlled agent's final distance to the goal."""
    ds = [record.agents[a].final_distance for a in record.active_agents()]
    ds = [d for d in ds if d is not None and math.isfinite(d)]
    return min(ds) if ds else None


def episode_vlm_calls(record: EpisodeRecord) -> int:
    return int(sum(record.agents[a].vlm.get("calls", 0) for a in record.active_agents()))


def vlm_failed(stats: dict[str, Any]) -> int:
    """Failed calls in an agent's VLM stats (``failed``, or the ``failures`` count/dict)."""
    if "failed" in stats:
        return int(stats["failed"])
    f = stats.get("failures", 0)
    return int(sum(f.values())) if isinstance(f, dict) else int(f)


def _rate(flags: list[bool]) -> float | None:
    return sum(flags) / len(flags) if flags else None


_VOLATILE = frozenset({"method", "run", "seed", "config", "variant", "version"})


def outcome_fingerprint(record: EpisodeRecord) -> str:
    """A hash of what happened in an episode (agents' outcomes and trajectories, VLM
    use, localisations, paths, tracker events, timing): equal for two runs that were the
    same sample, whatever their run index or seed."""
    d = {k: v for k, v in record.to_dict().items() if k not in _VOLATILE}
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def identical_runs(records: Iterable[EpisodeRecord]) -> list[dict[str, Any]]:
    """Runs whose outcome repeats an earlier run of the same episode (same method):
    ``{"suite", "episode", "run", "same_as_run"}`` each, in record order."""
    first: dict[tuple[str, str, int, str], int] = {}
    out = []
    for r in sorted(records, key=lambda r: (r.method, r.suite, r.episode, r.run)):
        k = (r.method, r.suite, int(r.episode), outcome_fingerprint(r))
        if k in first:
            out.append(
                {"suite": r.suite, "episode": r.episode, "run": r.run, "same_as_run": first[k]}
            )
        else:
            first[k] = int(r.run)
    return out


def identical_levels(records: Iterable[EpisodeRecord]) -> list[dict[str, Any]]:
    """Ablation levels whose runs repeat another level's exactly: for each team and axis,
    a level whose every run (the same suite, episode and run index) has the outcome of
    the same run at an earlier level. ``{"team", "axis", "level", "same_as", "runs"}``
    each, levels in record order: the level changed nothing the team did, so its row
    is not a second measurement."""
    runs: dict[tuple[str, str], dict[Any, dict[tuple, str]]] = {}
    for r in records:
        axis = (r.variant or {}).get("axis")
        if not axis or not r.ok:
            continue
        outcomes = runs.setdefault((r.team, axis), {}).setdefault(r.variant.get("value"), {})
        outcomes[(r.suite, int(r.episode), int(r.run))] = outcome_fingerprint(r)
    out = []
    for (team, axis), by_level in runs.items():
        seen: list[Any] = []
        for level, outcomes in by_level.items():
            same = next((o for o in seen if by_level[o] == outcomes), None)
            if same is None:
                seen.append(level)
            else:
                row = dict(team=team, axis=axis, level=level, same_as=same, runs=len(outcomes))
                out.append(row)
    return out


def _stat(
    ok: list[EpisodeRecord],
    distinct: list[EpisodeRecord],
    fn: Callable[[EpisodeRecord], float | None],
    keep: Callable[[EpisodeRecord], bool] = lambda r: True,
) -> Stat:
    return Stat.over_draws((fn(r) for r in ok if keep(r)), (fn(r) for r in distinct if keep(r)))


def summarize_method(records: list[EpisodeRecord]) -> MethodSummary:
    """The table row of one method's records (all with the same ``method`` label)."""
    if not records:
        raise ValueError("no records")
    ok = [r for r in records if r.ok]
    errors = len(records) - len(ok)
    repeats = identical_runs(ok)
    repeated = {(x["suite"], x["episode"], x["run"]) for x in repeats}
    distinct = [r for r in ok if (r.suite, r.episode, r.run) not in repeated]
    agents: tuple[str, ...] = tuple(a for a in AGENTS if any(a in r.active_agents() for r in ok))
    first = records[0]

    def sr(agent: str) -> float | None:
        if agent not in agents:
            return None
        return _rate([r.agents[agent].success for r in ok])

    def spl(agent: str) -> float | None:
        if agent not in agents or not ok:
            return None
        return sum(agent_spl(r, agent) for r in ok) / len(ok)

    def path(agent: str) -> Stat | None:
        if agent not in agents:
            return None
        return _stat(ok, distinct, lambda r: r.agents[agent].path_length)

    sr_uav, sr_ugv = sr("uav"), sr("ugv")
    sr_joint = _rate([joint_success(r) for r in ok])
    if sr_joint is None:
        cg = None
    elif sr_uav is not None and sr_ugv is not None:
        cg = sr_joint - min(sr_uav, sr_ugv)
    else:
        cg = 0.0
    return MethodSummary(
        method=first.method,
        team=first.team,
        variant=dict(first.variant),
        episodes=len(ok),
        errors=errors,
        agents=agents,
        SR_UGV=sr_ugv,
        SR_UAV=sr_uav,
        SR_joint=sr_joint,
        SPL=(sum(episode_spl(r) for r in ok) / len(ok)) if ok else None,
        SPL_UAV=spl("uav"),
        SPL_UGV=spl("ugv"),
        NE=_stat(ok, distinct, episode_ne),
        CG=cg,
        time=_stat(ok, distinct, lambda r: first_arrival(r)[1], joint_success),
        vlm_calls=_stat(ok, distinct, episode_vlm_calls),
        vlm_failures=_stat(
            ok, distinct, lambda r: sum(vlm_failed(r.agents[a].vlm) for a in r.active_agents())
        ),
        path_uav=path("uav"),
        path_ugv=path("ugv"),
        collisions_ugv=(
            _stat(ok, distinct, lambda r: r.agents["ugv"].collisions) if "ugv" in agents else None
        ),
        collisions_by_kind={a: collisions_by_kind(ok, a) for a in agents},
        cost_usd=float(sum(r.agents[a].vlm.get("cost_usd", 0.0) for r in ok for a in agents)),
        tokens=int(
            sum(
                r.agents[a].vlm.get("prompt_tokens", 0)
                + r.agents[a].vlm.get("completion_tokens", 0)
                for r in ok
                for a in agents
            )
        ),
        distinct_episodes=len({(r.suite, r.episode) for r in ok}),
        distinct_draws=len(distinct),
        identical_runs=repeats,
    )


def collisions_by_kind(records: Sequence[EpisodeRecord], agent: str) -> dict[str, float]:
    """Mean contact events per episode of ``agent`` by kind, over ``records``."""
    totals: dict[str, float] = {}
    for r in records:
        for kind, n in (r.agents[agent].collisions_by_kind or {}).items():
            totals[kind] = totals.get(kind, 0.0) + float(n)
    return {k: v / len(records) for k, v in totals.items()} if records else {}


def summarize(records: Iterable[EpisodeRecord]) -> dict[str, MethodSummary]:
    """Rows by method label, in order of first appearance."""
    groups: dict[str, list[EpisodeRecord]] = {}
    for r in records:
        groups.setdefault(r.method, []).append(r)
    return {m: summarize_method(rs) for m, rs in groups.items()}
