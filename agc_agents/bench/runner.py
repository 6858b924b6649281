"""One episode of one method, from spec to record: ``run_episode(spec) -> EpisodeRecord``.

The runner builds the env (:func:`agc_env.parallel_env`) and the team
(:func:`agc_agents.make_team`), steps them until the episode ends, and reads the
outcome from the simulator's ground truth (``env.unwrapped.sim``), never from what the
policies believe. An episode ends when the env ends it (both agents arrived, or the
time budget) or when every agent the method controls has arrived (a single-agent
baseline's idle teammate never arrives, so waiting for it would only burn time).
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from agc_agents.bench.attribution import annotate_localisation, attribute, check_path
from agc_agents.bench.errors import EpisodeTimeout
from agc_agents.bench.metrics import first_arrival, joint_success
from agc_agents.bench.records import AGENTS, AgentOutcome, EpisodeRecord, jsonable

METHOD_AGENTS: dict[str, tuple[str, ...]] = {
    "agc-vln": ("uav", "ugv"),
    "agc-vln-perceived": ("uav", "ugv"),
    "uav-3dspf": ("uav",),
    "uav-spf": ("uav",),
    "ugv-fpv": ("ugv",),
}
"""The agents each built-in method controls (others idle: hover / brake)."""

CAMERAS_READ: dict[str, tuple[str, ...]] = {
    "agc-vln": ("uav",),
    "agc-vln-perceived": ("uav",),
    "uav-3dspf": ("uav",),
    "uav-spf": ("uav",),
    "ugv-fpv": ("ugv",),
}
"""Whose camera each built-in method looks through. AGC-VLN's UGV plans on the UAV's
shared map and never reads its own hood camera; idle teammates read nothing. The other
cameras are switched off (``<agent>_camera.enabled=False``), which changes no outcome
and saves their rendering; ``--set env.ugv_camera.enabled=true`` turns one back on."""

MAX_LOG = {"localisations": 300, "planned_paths": 100, "tracker_events": 300}
"""Caps on the per-episode logs kept in a record (a line stays small)."""


def derive_seed(base: int, episode: int, run: int) -> int:
    """The seed of run ``run`` of episode ``episode``: a 31-bit number from (bench seed,
    episode index, run index), stable across processes, machines and Python versions
    (SHA-256 of ``"base|episode|run"``, not ``hash``).

    The method is deliberately not part of it: every method (and every ablation value)
    faces the same draw of conditions and agent draws in run ``r`` of episode ``e``, so
    the table is a paired comparison."""
    text = f"{int(base)}|{int(episode)}|{int(run)}"
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:4], "big") & 0x7FFFFFFF


@dataclass(frozen=True)
class VLMSpec:
    """Which VLM to build in the worker: ``model`` is ``"offline"`` or a litellm model
    string; ``cache`` a read-through cache file; ``replay`` a cache file to answer from
    only (a miss is a failed reply); ``options`` go to the client's constructor."""

    model: str = "offline"
    api_base: str | None = None
    cache: str | None = None
    replay: str | None = None
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def remote(self) -> bool:
        """Whether queries go over the network (I/O-bound: run episodes in threads)."""
        return self.model != "offline" and self.replay is None

    def build(self):
        """The client: offline responder or litellm, wrapped in the cache if asked."""
        from agc_agents import vlm

        if self.model == "offline":
            inner = vlm.OfflineVLM(**self.options)
        else:
            inner = vlm.LiteLLMClient(self.model, api_base=self.api_base, **self.options)
        if self.replay:
            return vlm.CachedClient(inner, self.replay, mode="replay")
        if self.cache:
            return vlm.CachedClient(inner, self.cache, mode="rw")
        return inner

    def to_dict(self) -> dict[str, Any]:
        return jsonable(asdict(self))


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything a worker needs to run one episode (picklable, JSON-able).

    ``method`` is the record's label (``"agc-vln"`` or a variant such as
    ``"agc-vln@altitude=30"``); ``team`` the name for :func:`agc_agents.make_team`;
    ``env_options`` :class:`agc_env.config.EnvConfig` keys (dotted for nested);
    ``team_options`` keyword arguments of ``make_team``; ``video`` an MP4 path or None;
    ``wall_limit_s`` the episode's wall-time limit (past it the episode is an error record
    of kind ``deadline``; it changes no result that finishes in time); ``factory`` the
    ``module:attr`` of a team registered with :func:`agc_agents.register_team`, so
    workers that never saw the registration can build it.
    """

    method: str
    team: str
    suite: str
    episode: int
    run: int
    seed: int
    env_options: dict[str, Any] = field(default_factory=dict)
    team_options: dict[str, Any] = field(default_factory=dict)
    vlm: VLMSpec = field(default_factory=VLMSpec)
    variant: dict[str, Any] = field(default_factory=dict)
    video: str | None = None
    video_fps: float = 4.0
    trajectory_hz: float = 1.0
    wall_limit_s: float | None = None
    factory: str | None = None

    @property
    def key(self) -> tuple[str, str, int, int]:
        return (self.method, self.suite, int(self.episode), int(self.run))

    def config(self) -> dict[str, Any]:
        """The full config stored in the record: the resolved env config included."""
        from agc_env.config import EnvConfig

        return jsonable(
            {
                "method": self.method,
                "team": self.team,
                "suite": self.suite,
                "episode": self.episode,
                "run": self.run,
                "seed": self.seed,
                "env": EnvConfig.from_dict(dict(self.env_options)).to_dict(),
                "env_overrides": dict(self.env_options),
                "team_options": dict(self.team_options),
                "vlm": self.vlm.to_dict(),
                "variant": dict(self.variant),
            }
        )

    def base_record(self, **fields: Any) -> EpisodeRecord:
        return EpisodeRecord(
            method=self.method,
            suite=self.suite,
            episode=int(self.episode),
            run=int(self.run),
            seed=int(self.seed),
            team=self.team,
            variant=dict(self.variant),
            **fields,
        )

    def error_record(self, text: str, kind: str = "exception") -> EpisodeRecord:
        """The record of an episode that produced no result: status ``"error"``, the
        reason (a traceback for ``kind="exception"``) and its
        :mod:`~agc_agents.bench.errors` kind."""
        try:
            config = self.config()
        except Exception:  # a bad option may be what failed; keep the raw spec
            config = jsonable(asdict(self))
        return self.base_record(status="error", error=text, error_kind=kind, config=config)


def camera_options(team_name: str, team: Any, env_options: dict[str, Any]) -> dict[str, Any]:
    """``env_options`` with the cameras nobody reads switched off (user settings win).

    The team's ``cameras`` attribute (agents whose images it reads) overrides the table
    :data:`CAMERAS_READ`; an unknown team keeps every camera.
    """
    read = getattr(team, "cameras", None)
    if read is None:
        read = CAMERAS_READ.get(team_name, AGENTS)
    out = dict(env_options)
    for agent in AGENTS:
        key = f"{agent}_camera.enabled"
        user = key in out or any(
            k == f"{agent}_camera" or k.startswith(f"{agent}_camera.enabled") for k in out
        )
        if agent not in read and not user:
            out[key] = False
    return out


def active_agents(team_name: str, team: Any) -> tuple[str, ...]:
    """The agents a team controls: its ``active_agents`` attribute, else the built-in
    table, else those of its per-agent policies that are not idle (Hover / Park)."""
    declared = getattr(team, "active_agents", None)
    if declared:
        return tuple(a for a in AGENTS if a in declared)
    if team_name in METHOD_AGENTS:
        return METHOD_AGENTS[team_name]
    policies = getattr(team, "policies", None)
    if isinstance(policies, dict):
        from agc_agents.policy import Hover, Park

        return tuple(
            a for a in AGENTS if a in policies and not isinstance(policies[a], (Hover, Park))
        )
    return AGENTS


def _idle_action(agent: str) -> np.ndarray:
    return np.zeros(4, np.float32) if agent == "uav" else np.array([0, 0, 1], np.float32)


def _find(log: dict[str, Any], key: str, agent: str | None) -> list[dict[str, Any]]:
    """A list-valued log entry: under the agent's own log, else at the top level."""
    if agent and isinstance(log.get(agent), dict) and isinstance(log[agent].get(key), list):
        return [dict(x) for x in log[agent][key]]
    v = log.get(key)
    return [dict(x) for x in v] if isinstance(v, list) else []


WALL_LATENCY_KEYS = ("latency_s", "latency_mean_s", "latency_max_s")


def _vlm_stats(log: dict[str, Any], agent: str, keep_latency: bool) -> dict[str, Any]:
    """An agent's VLM stats from a team log: ``log[agent]["vlm"]["stats"]`` (a
    :class:`~agc_agents.vlm.stats.CallStats` dict), or ``log["vlm"][agent]``.

    Wall-clock latencies are kept only for a remote model (``keep_latency``); for the
    offline responder or a replay they are the harness's own CPU time, and dropping them
    (``null``) keeps the records of a seeded run byte-identical."""
    stats: dict[str, Any] = {}
    a = log.get(agent)
    v = log.get("vlm")
    if isinstance(a, dict) and isinstance(a.get("vlm"), dict):
        stats = dict(a["vlm"].get("stats", a["vlm"]))
    elif isinstance(v, dict) and isinstance(v.get(agent), dict):
        stats = dict(v[agent].get("stats", v[agent]))
    if not keep_latency:
        for k in WALL_LATENCY_KEYS:
            if k in stats:
                stats[k] = None
    return stats


def _planar(points: Any) -> list[list[float]] | None:
    """Logged points as ``[[x, y], ...]``. Policies log in the world frame whatever the
    env's ``pose_frame`` (they convert reported poses with
    :class:`agc_agents.geometry.FrameAdapter`), so no conversion is needed here."""
    if points is None:
        return None
    arr = np.asarray(points, dtype=float)
    if arr.size == 0:
        return []
    return arr.reshape(-1, arr.shape[-1])[:, :2].tolist()


class _Video:
    """MP4 of the env's ``rgb_array`` frames (overview + both cameras), via imageio."""

    def __init__(self, path: str, fps: float):
        from pathlib import Path

        import imageio.v2 as imageio

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.writer = imageio.get_writer(
            path, fps=fps, codec="libx264", macro_block_size=1, quality=7
        )

    def add(self, frame: np.ndarray) -> None:
        h, w = frame.shape[:2]
        self.writer.append_data(np.ascontiguousarray(frame[: h - h % 2, : w - w % 2]))

    def close(self) -> None:
        self.writer.close()


def run_episode(spec: EpisodeSpec, vlm: Any = None) -> EpisodeRecord:
    """Run one episode and return its record (exceptions propagate: executors turn them
    into error records). ``vlm`` overrides the client built from ``spec.vlm`` (threads
    share one rate-limited client)."""
    import agc_env
    from agc_agents.bench.remote import FailureTally
    from agc_agents.team import make_team

    started = time.monotonic()
    client = vlm if vlm is not None else spec.vlm.build()
    tally = FailureTally(client)
    team = make_team(spec.team, vlm=tally, factory=spec.factory, **spec.team_options)
    env_options = camera_options(spec.team, team, spec.env_options)
    env = agc_env.parallel_env(
        suite=spec.suite,
        episodes=spec.episode,
        seed=spec.seed,
        render_mode="rgb_array" if spec.video else None,
        config_overrides=env_options,
    )
    video = _Video(spec.video, spec.video_fps) if spec.video else None
    deadline = started + spec.wall_limit_s if spec.wall_limit_s else None
    try:
        record = _loop(spec, env, team, video, env_options, deadline)
    finally:
        if video is not None:
            video.close()
        env.close()
        close = getattr(client, "close", None)
        if vlm is None and callable(close):
            close()
    verdict = tally.verdict()
    if verdict is not None:  # the episode measured the server, not the method
        record.status, record.error_kind, record.error = "error", "vlm_unavailable", verdict
    return record


def _loop(
    spec: EpisodeSpec,
    env: Any,
    team: Any,
    video: _Video | None,
    env_options: dict[str, Any],
    deadline: float | None,
) -> EpisodeRecord:
    observations, infos = env.reset(seed=spec.seed)
    sim = env.unwrapped.sim
    team.reset(infos, seed=spec.seed)
    active = active_agents(spec.team, team)
    min_dist = {a: sim.distance(a) for a in AGENTS}
    start = {a: sim.position(a).copy() for a in AGENTS}
    path_at_arrival: dict[str, float] = {}
    next_frame = 0.0
    steps = 0
    # frames no policy will read are left unrendered (a video shows every frame)
    frames_wanted = getattr(team, "frames_wanted", None) if video is None else None
    while env.agents:
        if video is not None and sim.time >= next_frame - 1e-9:
            video.add(env.render())
            next_frame += 1.0
        actions = team.act(observations, infos)
        actions = {a: actions.get(a, _idle_action(a)) for a in env.agents}
        if callable(frames_wanted):
            env.unwrapped.set_frames_wanted(frames_wanted())
        observations, _, _, _, infos = env.step(actions)
        steps += 1
        for a in AGENTS:
            min_dist[a] = min(min_dist[a], sim.distance(a))
            if a not in path_at_arrival and sim.success(a):
                path_at_arrival[a] = sim.path_length(a)
        if active and all(sim.success(a) for a in active):
            break
        if deadline is not None and time.monotonic() > deadline:
            raise EpisodeTimeout(
                f"episode exceeded its wall-time limit of {spec.wall_limit_s:g} s at sim "
                f"time {sim.time:.1f} s of {sim.time_budget:g} s"
            )
    if video is not None:
        video.add(env.render())
    episode_log = getattr(team, "episode_log", None)  # optional for a user's own team
    log = jsonable((episode_log() if callable(episode_log) else None) or {})
    goal = np.asarray(sim.scenario.goal, dtype=float)

    agents: dict[str, AgentOutcome] = {}
    stride = max(1, int(round(1.0 / (spec.trajectory_hz * sim.config.dt))))
    for a in AGENTS:
        traj = np.asarray(sim.records[a].trajectory, dtype=float)
        idx = list(range(0, len(traj), stride))
        if len(traj) and idx[-1] != len(traj) - 1:
            idx.append(len(traj) - 1)
        samples = [[round(i * sim.config.dt, 3), *np.round(traj[i], 3).tolist()] for i in idx]
        if a == "ugv":
            ref, _ = sim.town.shortest_drivable_path(start[a][:2], goal[:2])
        else:
            ref = float(np.linalg.norm(start[a] - goal))
        n_coll, by_kind = sim.collisions(a)
        agents[a] = AgentOutcome(
            active=a in active,
            success=bool(sim.success(a)),
            arrival_time=sim.records[a].arrival_time,
            final_distance=float(sim.distance(a)),
            min_distance=float(min_dist[a]),
            path_length=float(sim.path_length(a)),
            path_length_at_arrival=path_at_arrival.get(a),
            shortest_path=float(ref) if ref is not None and math.isfinite(ref) else None,
            collisions=int(n_coll),
            collisions_by_kind=dict(by_kind),
            vlm=_vlm_stats(log, a, keep_latency=spec.vlm.remote),
            trajectory=samples,
        )

    localisations = _find(log, "localisations", "uav")[: MAX_LOG["localisations"]]
    for loc in localisations:
        if loc.get("world_xy") is not None:
            loc["world_xy"] = _planar(loc["world_xy"])[0]
        loc.update(annotate_localisation(loc.get("world_xy"), sim.scenario))
    paths = _find(log, "planned_paths", "ugv") or _find(log, "paths", "ugv")
    paths = paths[: MAX_LOG["planned_paths"]]
    for p in paths:
        pts = _planar(p.get("world_points"))
        p["world_points"] = pts
        p["check"] = check_path(pts, sim.town) if pts else None
    events = _find(log, "tracker_events", "ugv")[: MAX_LOG["tracker_events"]]

    config = spec.config()
    config["env"] = jsonable(sim.config.to_dict())  # as run, cameras switched off included
    config["env_applied"] = jsonable(env_options)
    config["appearance"] = jsonable(sim.appearance.to_dict())  # the conditions drawn
    config["traffic"] = sim.traffic_info()  # the suite's density unless env.traffic.* set
    record = spec.base_record(
        episode_id=sim.scenario.id,
        config=config,
        agents=agents,
        sim_time=float(sim.time),
        steps=steps,
        time_budget=float(sim.time_budget),
        success_radius=float(sim.success_radius),
        localisations=localisations,
        planned_paths=paths,
        tracker_events=events,
    )
    record.success = joint_success(record)
    record.first_arrival_agent, record.first_arrival_time = first_arrival(record)
    record.failure_stage, record.failure_detail = attribute(record)
    record.failure_detail = record.failure_detail or ""
    return record
