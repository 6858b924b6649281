"""A benchmark run: methods x episodes x runs (x ablation variants) into a run directory.

:func:`run_benchmark` expands a :class:`BenchConfig` into :class:`EpisodeSpec` s,
skips those already recorded in ``out`` (resume), runs the rest with the chosen
executor while a progress line shows episodes done, joint success and time left, and
rebuilds the summary. The ``agc-vln bench`` and ``agc-vln ablate`` commands are thin
layers over it.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

from agc_agents.bench.errors import STOPPING_KINDS
from agc_agents.bench.executors import default_workers, run_batch
from agc_agents.bench.progress import Progress
from agc_agents.bench.records import EpisodeRecord, RunDir, jsonable
from agc_agents.bench.remote import LimitedClient, preflight
from agc_agents.bench.report import Report, build_report
from agc_agents.bench.runner import EpisodeSpec, VLMSpec, derive_seed, run_episode
from agc_agents.vlm.breaker import DEFAULT_THRESHOLD as DEFAULT_BREAKER_THRESHOLD
from agc_agents.vlm.breaker import CircuitBreaker

DEFAULT_METHODS = ("agc-vln", "agc-vln-perceived", "uav-3dspf", "uav-spf", "ugv-fpv")
ANNOTATION_LEVELS = ("none", "goal", "car_goal", "car_goal_line", "full")
ALTITUDES = (30.0, 60.0, 90.0, 120.0)
ABLATIONS = ("altitude", "annotation", "backbone", "appearance")
DEFAULT_WALL_LIMIT_S = 1800.0
"""Default wall-time limit of one episode: far above a healthy one (seconds offline, a few
minutes against a remote model), low enough that a stuck one cannot hold a batch."""


@dataclass(frozen=True)
class Variant:
    """One value of an ablation sweep: a label suffix and the options it changes."""

    axis: str
    value: Any
    env_options: dict[str, Any] = field(default_factory=dict)
    team_options: dict[str, Any] = field(default_factory=dict)
    model: str | None = None

    @property
    def suffix(self) -> str:
        return f"@{self.axis}={self.value}"


def ablation_variants(axis: str, values: Sequence[Any] | None = None) -> list[Variant]:
    """The paper's sweeps: ``altitude`` (UAV start height, m: 30/60/90/120), ``annotation``
    (the shared map's five levels), ``backbone`` (VLM model strings, ``values`` needed)."""
    if axis == "altitude":
        vals = [float(v) for v in (values or ALTITUDES)]
        return [Variant("altitude", _num(v), env_options={"uav_altitude": v}) for v in vals]
    if axis == "annotation":
        vals = list(values or ANNOTATION_LEVELS)
        bad = [v for v in vals if v not in ANNOTATION_LEVELS]
        if bad:
            raise ValueError(f"annotation levels are {ANNOTATION_LEVELS}, got {bad}")
        return [Variant("annotation", v, team_options={"annotation": v}) for v in vals]
    if axis == "appearance":
        return appearance_variants(values)
    if axis == "backbone":
        if not values:
            raise ValueError("the backbone sweep needs model strings (--models a,b,...)")
        return [Variant("backbone", v, model=str(v)) for v in values]
    raise ValueError(f"ablation axis must be one of {ABLATIONS}, got {axis!r}")


def appearance_variants(values: Sequence[Any] | None = None) -> list[Variant]:
    """``fixed`` (every factor off), each factor of the appearance alone at its typical
    strength (``agc_env.sensors.appearance.STRENGTH``) on the fixed look, and the
    ``varied`` mix."""
    from agc_env.sensors.appearance import FACTOR_GROUPS, STRENGTH

    levels = ["fixed", *FACTOR_GROUPS, "varied"]
    vals = list(values or levels)
    bad = [v for v in vals if v not in levels]
    if bad:
        raise ValueError(f"appearance levels are {levels}, got {bad}")
    out = []
    for v in vals:
        opts: dict[str, Any] = {"appearance.distribution": "varied" if v == "varied" else "fixed"}
        for name in FACTOR_GROUPS.get(v, ()):
            opts[f"appearance.{name}"] = STRENGTH[name]
        out.append(Variant("appearance", v, env_options=opts))
    return out


def _num(v: float) -> int | float:
    return int(v) if float(v).is_integer() else v


@dataclass
class BenchConfig:
    """What to run. ``episodes=None``: the whole suite. ``workers=None``: all cores
    (processes) or ``2 * max_in_flight`` (threads, for a remote VLM). ``executor``:
    ``local`` (processes for the offline VLM, threads for a remote one), ``processes``,
    ``threads``, ``serial`` or ``ray``. ``video``: MP4s of the first N episodes of
    each method (run 0) under ``out/videos``.

    Guards (none changes a result): ``wall_limit_s`` per episode (None: no limit);
    ``breaker_threshold`` consecutive failed remote VLM calls stop the batch;
    ``preflight`` sends one test query to a remote model before the first episode;
    ``progress_every`` episodes per progress line when stderr is not a terminal (None:
    about 20 lines per run)."""

    out: str
    suite: str = "town10hd"
    methods: tuple[str, ...] = DEFAULT_METHODS
    runs: int = 2
    episodes: tuple[int, ...] | None = None
    vlm: VLMSpec = field(default_factory=VLMSpec)
    workers: int | None = None
    executor: str = "local"
    seed: int = 0
    video: int = 0
    env_options: dict[str, Any] = field(default_factory=dict)
    team_options: dict[str, Any] = field(default_factory=dict)
    variants: tuple[Variant, ...] = ()
    max_in_flight: int = 4
    rpm: float | None = None
    progress: bool = True
    ray_address: str | None = None
    start_method: str = "spawn"
    figures: bool = True
    wall_limit_s: float | None = DEFAULT_WALL_LIMIT_S
    breaker_threshold: int = DEFAULT_BREAKER_THRESHOLD
    preflight: bool = True
    progress_every: int | None = None

    def protocol(self) -> dict[str, Any]:
        """What must not change between a run and its resumption."""
        return jsonable(
            {
                "suite": self.suite,
                "seed": self.seed,
                "vlm": {"model": self.vlm.model, "options": self.vlm.options},
                "env_options": self.env_options,
                "team_options": self.team_options,
                "ablation": [v.axis for v in self.variants[:1]],
            }
        )

    def to_dict(self) -> dict[str, Any]:
        return jsonable(
            {
                "suite": self.suite,
                "methods": list(self.methods),
                "runs": self.runs,
                "episodes": list(self.episodes) if self.episodes is not None else None,
                "vlm": self.vlm.to_dict(),
                "workers": self.workers,
                "executor": self.executor,
                "seed": self.seed,
                "video": self.video,
                "env_options": self.env_options,
                "team_options": self.team_options,
                "variants": [
                    {
                        "axis": v.axis,
                        "value": v.value,
                        "env_options": v.env_options,
                        "team_options": v.team_options,
                        "model": v.model,
                    }
                    for v in self.variants
                ],
                "max_in_flight": self.max_in_flight,
                "rpm": self.rpm,
                "protocol": self.protocol(),
            }
        )


def suite_size(suite: str) -> int:
    from agc_env.scenario import load_suite

    return len(load_suite(suite))


def check_episodes(episodes: Sequence[int], size: int, suite: str) -> None:
    """Raise ``SuiteError`` for an index outside the suite (``0 .. size - 1``)."""
    from agc_env.scenario import SuiteError

    bad = [i for i in episodes if not 0 <= int(i) < size]
    if bad:
        shown = ", ".join(map(str, bad[:5])) + (", ..." if len(bad) > 5 else "")
        raise SuiteError(
            f"episode {shown} out of range: suite {suite!r} has {size} episodes (0-{size - 1})"
        )


def make_specs(config: BenchConfig) -> list[EpisodeSpec]:
    """All episode specs, ordered run-major then episode then method, so a partial run
    covers every method evenly."""
    from agc_agents.team import factory_path

    size = suite_size(config.suite)
    episodes = list(config.episodes) if config.episodes is not None else list(range(size))
    check_episodes(episodes, size, config.suite)
    factories = {m: factory_path(m) for m in config.methods}
    variants: Sequence[Variant | None] = config.variants or (None,)
    first_video = set(episodes[: max(0, config.video)])
    specs = []
    for run in range(config.runs):
        for ep in episodes:
            for method in config.methods:
                for v in variants:
                    label = method + (v.suffix if v else "")
                    vlm = replace(config.vlm, model=v.model) if v and v.model else config.vlm
                    video = None
                    if run == 0 and ep in first_video:
                        name = "".join(c if c.isalnum() or c in "-_.=@" else "_" for c in label)
                        video = str(Path(config.out) / "videos" / f"{name}_{ep:03d}_r{run}.mp4")
                    specs.append(
                        EpisodeSpec(
                            method=label,
                            team=method,
                            suite=config.suite,
                            episode=ep,
                            run=run,
                            seed=derive_seed(config.seed, ep, run),
                            env_options={**config.env_options, **(v.env_options if v else {})},
                            team_options={**config.team_options, **(v.team_options if v else {})},
                            vlm=vlm,
                            variant={"axis": v.axis, "value": v.value} if v else {},
                            video=video,
                            wall_limit_s=config.wall_limit_s,
                            factory=factories[method],
                        )
                    )
    return specs


def run_benchmark(
    config: BenchConfig,
    on_record: Callable[[EpisodeRecord], None] | None = None,
    episode_fn: Callable[..., EpisodeRecord] = run_episode,
) -> Report:
    """Run what ``out`` does not hold yet, then rebuild and return the report.

    The specs are built (suite, episode indices) and a remote model is checked
    (:func:`~agc_agents.bench.remote.preflight`) before ``out`` is created, so a bad
    suite or model leaves nothing behind. ``episode_fn(spec, vlm=None)`` runs one episode
    (default :func:`run_episode`; a replacement must be picklable for process executors).

    An error record of a stopping kind (the circuit breaker opened, a corrupt cache) stops
    the batch: nothing new starts, and the report's ``stopped`` says why.
    """
    specs = make_specs(config)
    warnings: list[str] = []
    if config.preflight:
        for vlm in {repr(s.vlm): s.vlm for s in specs}.values():
            note = preflight(vlm)
            if note:
                warnings.append(note)
    rd = RunDir(config.out)
    rd.open(config.to_dict(), protocol_keys=("protocol",))
    done = rd.done_keys()
    todo = [s for s in specs if s.key not in done]
    progress = Progress(len(todo), enabled=config.progress, every=config.progress_every)
    for note in warnings:
        progress.write(f"warning: {note}")

    remote = any(s.vlm.remote for s in todo)
    executor = config.executor
    if executor == "local":
        executor = "threads" if remote else "processes"
    fn: Callable[[EpisodeSpec], EpisodeRecord] = episode_fn
    workers = config.workers
    if executor == "threads":
        # one shared client per VLM, bounding requests in flight across all threads
        workers = workers or 2 * config.max_in_flight
        clients: dict[str, Any] = {}
        for s in todo:
            if repr(s.vlm) not in clients:
                client: Any = LimitedClient(s.vlm.build(), config.max_in_flight, config.rpm)
                if s.vlm.remote:
                    client = CircuitBreaker(client, config.breaker_threshold)
                clients[repr(s.vlm)] = client

        def fn(spec: EpisodeSpec) -> EpisodeRecord:
            return episode_fn(spec, vlm=clients[repr(spec.vlm)])

    else:
        workers = workers or default_workers()
        if remote:
            fn = partial(guarded_episode, episode_fn, config.breaker_threshold)

    stopped: list[str] = []
    with rd.writer() as writer:

        def handle(record: EpisodeRecord) -> None:
            writer.write(record)
            progress.update(record)
            if on_record is not None:
                on_record(record)
            if record.error_kind in STOPPING_KINDS and not stopped:
                stopped.append(error_line(record))

        # a hung episode is cut by the runner at its limit; a worker that cannot even
        # get there (stuck in C code) is killed a little later
        hard_limit = config.wall_limit_s * 1.1 + 30.0 if config.wall_limit_s else None
        try:
            run_batch(
                todo,
                fn,
                handle,
                executor=executor,
                workers=min(workers, max(1, len(todo))),
                ray_address=config.ray_address,
                start_method=config.start_method,
                should_stop=lambda: bool(stopped),
                time_limit_s=hard_limit,
            )
        finally:
            progress.close()
    report = build_report(rd.path, figures=config.figures)
    report.stopped = stopped[0] if stopped else None
    report.notes = warnings + report.notes
    return report


_BREAKERS: dict[str, CircuitBreaker] = {}


def guarded_episode(
    episode_fn: Callable[..., EpisodeRecord], threshold: int, spec: EpisodeSpec
) -> EpisodeRecord:
    """``episode_fn`` with this process's circuit breaker around a remote model (one
    breaker per VLM per worker process, kept across its episodes)."""
    if not spec.vlm.remote:
        return episode_fn(spec)
    key = repr(spec.vlm)
    if key not in _BREAKERS:
        _BREAKERS[key] = CircuitBreaker(spec.vlm.build(), threshold)
    return episode_fn(spec, vlm=_BREAKERS[key])


def error_line(record: EpisodeRecord) -> str:
    """The last line of a record's error text (the exception and its message), without
    the exception's module path."""
    import re

    lines = (record.error or "").strip().splitlines()
    if not lines:
        return record.error_kind or "error"
    return re.sub(r"^[A-Za-z_][\w.]*\.(?=\w+: )", "", lines[-1])


def default_out() -> str:
    """``results/<timestamp>`` under the current directory."""
    import time

    return os.path.join("results", time.strftime("%Y%m%d-%H%M%S"))
