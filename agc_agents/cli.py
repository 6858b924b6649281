"""The ``agc-vln`` command: ``bench``, ``ablate``, ``report``, ``episodes``, ``serve``.

Each subcommand is an ``add_<name>(subparsers)`` function that declares its arguments
and sets ``func``; :data:`SUBCOMMANDS` lists them in the order ``--help`` shows.

Exit codes: 0 done; 1 every episode of the run failed; 2 bad input (nothing was run and
no results folder is left behind) or a remote model that cannot be used; 3 the batch
was stopped early (circuit breaker, corrupt cache) or most VLM calls failed; 130
interrupted (Ctrl-C; the command to resume is printed).

``--set key=value`` routing (repeatable):

- ``env.KEY=VALUE``: an :class:`agc_env.config.EnvConfig` field, dotted for nested
  cameras (``env.uav_camera.rate_hz=2``, ``env.time_budget=60``);
- ``team.KEY=VALUE``: a keyword argument of :func:`agc_agents.make_team`
  (``team.annotation=goal``);
- ``vlm.KEY=VALUE``: a keyword argument of the VLM client (``vlm.temperature=0``,
  ``vlm.timeout=30``);
- a bare ``KEY=VALUE`` whose first part is an EnvConfig field goes to the env.

Values are parsed as JSON where they parse (numbers, ``true``, ``null``, lists), else
kept as strings; env values are then coerced to the config field's type.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import os
import shlex
import signal
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

SET_PREFIXES = ("env", "team", "vlm")
MAX_EPISODE_INDICES = 100_000


class UsageError(ValueError):
    """A bad command-line value (exit code 2, message without a traceback)."""


def parse_episodes(text: str | None) -> tuple[int, ...] | None:
    """``"0-9"``, ``"3,7,12"`` or ``"0-4,10"`` to sorted unique indices; None for all."""
    if text is None or text.strip().lower() in ("", "all"):
        return None
    out: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, dash, hi = part.partition("-")
        try:
            a, b = int(lo), int(hi) if dash else int(lo)
        except ValueError:
            raise ValueError(
                f"--episodes: {part!r} is not an index or a range; "
                'use e.g. "0-9", "3,7,12" or "all"'
            ) from None
        if b < a:
            raise ValueError(f"--episodes: bad episode range {part!r} (end before start)")
        if a < 0:
            raise ValueError("--episodes: episode indices must be >= 0")
        if b - a >= MAX_EPISODE_INDICES:
            raise ValueError(f"--episodes: range {part!r} is too long")
        out.update(range(a, b + 1))
    if not out:
        raise ValueError(f"--episodes: no index in {text!r}")
    return tuple(sorted(out))


def parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def check_finite(key: str, value: Any) -> None:
    """Raise ``ValueError`` if ``value`` is (or holds) NaN or an infinity, as a number or
    as text such as ``"nan"`` or ``"inf"``."""
    if isinstance(value, (list, tuple)):
        for v in value:
            check_finite(key, v)
        return
    if isinstance(value, dict):
        for k, v in value.items():
            check_finite(f"{key}.{k}", v)
        return
    if isinstance(value, bool):
        return
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            return
    elif isinstance(value, (int, float)):
        number = float(value)
    else:
        return
    if not math.isfinite(number):
        raise ValueError(f"--set {key}={value}: must be a finite number")


def route_settings(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``--set`` items to ``{"env": {...}, "team": {...}, "vlm": {...}}`` (see module doc)."""
    from agc_env.config import EnvConfig

    env_fields = {f.name for f in dataclasses.fields(EnvConfig)}
    out: dict[str, dict[str, Any]] = {p: {} for p in SET_PREFIXES}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set wants key=value, got {item!r}")
        head, dot, rest = key.partition(".")
        parsed = parse_value(value)
        check_finite(key, parsed)
        if head in SET_PREFIXES and dot and rest:
            out[head][rest] = parsed
        elif head in env_fields:
            out["env"][key] = parsed
        else:
            raise ValueError(
                f"--set {key}: unknown key; use env.<EnvConfig field>, team.<make_team "
                f"option> or vlm.<client option> (env fields: {', '.join(sorted(env_fields))})"
            )
    if out["env"]:
        EnvConfig.from_dict(out["env"])  # fail here, not in every worker
    return out


def _add_run_options(p: argparse.ArgumentParser, default_methods: str | None) -> None:
    """The options of a run; ``default_methods=None``: the command fills them in."""
    p.add_argument(
        "--suite",
        default="town10hd",
        help="a shipped suite (town10hd, town10hd-hard, ...; docs/suites.md), "
        "procedural:SEED, an .xodr path or a suite .json",
    )
    p.add_argument(
        "--methods",
        default=default_methods,
        help=f"comma-separated team names, or a factory of your own as module:function "
        f"(default: {default_methods or 'those of the axis'}; see agc_agents.register_team)",
    )
    p.add_argument("--runs", type=int, default=2, help="runs per episode (default 2)")
    p.add_argument("--episodes", default=None, help='indices: "0-9", "3,7,12" (default: all)')
    p.add_argument(
        "--vlm",
        default="offline",
        help="offline (default) or a litellm model string, e.g. gemini/gemini-2.0-flash",
    )
    p.add_argument("--api-base", default=None, help="server URL for self-hosted models")
    p.add_argument(
        "--cache", default=None, metavar="PATH", help="read-through VLM reply cache (SQLite file)"
    )
    p.add_argument(
        "--replay",
        default=None,
        metavar="PATH",
        help="answer only from this cache (no model calls; a miss fails the query)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="parallel episodes (default: all cores; threads for a remote VLM)",
    )
    p.add_argument(
        "--executor",
        default="local",
        choices=("local", "processes", "threads", "serial", "ray"),
        help="local (default): processes, or threads for a remote VLM",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        help="with --executor ray: a Ray cluster's address (default: start a local Ray)",
    )
    p.add_argument(
        "--max-in-flight", type=int, default=4, help="remote VLM: most requests at once (default 4)"
    )
    p.add_argument(
        "--rpm",
        type=float,
        default=None,
        help="remote VLM: most requests per minute (default: unlimited)",
    )
    p.add_argument(
        "--episode-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="wall-time limit of one episode; past it the episode is an error record "
        "(default 1800; 0: none)",
    )
    p.add_argument(
        "--max-failures",
        type=int,
        default=None,
        metavar="N",
        help="remote VLM: stop the batch after N consecutive failed calls (default 10)",
    )
    p.add_argument(
        "--no-preflight",
        action="store_true",
        help="remote VLM: skip the test query sent before the first episode",
    )
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument(
        "--video",
        type=int,
        default=0,
        metavar="N",
        help="MP4s of the first N episodes of each method (needs imageio)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="run directory (default results/<timestamp>); rerun with the same --out to resume",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env.KEY=V, team.KEY=V or vlm.KEY=V (repeatable)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--progress-every",
        type=int,
        default=None,
        metavar="N",
        help="when stderr is not a terminal: a progress line every N episodes "
        "(default: about 20 lines per run)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip matplotlib figures")


def _config_from_args(args: argparse.Namespace, variants=()) -> Any:
    try:
        return _build_config(args, variants)
    except UsageError:
        raise
    except ValueError as e:  # includes agc_env's ConfigError and SuiteError
        raise UsageError(str(e)) from None


def _check_counts(args: argparse.Namespace) -> None:
    if args.runs < 1:
        raise ValueError("--runs must be >= 1")
    if args.video < 0:
        raise ValueError("--video must be >= 0")
    if args.workers is not None and args.workers < 1:
        raise ValueError("--workers must be >= 1")
    if args.max_in_flight < 1:
        raise ValueError("--max-in-flight must be >= 1")
    if args.rpm is not None and not (math.isfinite(args.rpm) and args.rpm > 0):
        raise ValueError("--rpm must be a number > 0")
    if args.episode_timeout is not None and not (
        math.isfinite(args.episode_timeout) and args.episode_timeout >= 0
    ):
        raise ValueError("--episode-timeout must be a number of seconds >= 0 (0: no limit)")
    if args.max_failures is not None and args.max_failures < 1:
        raise ValueError("--max-failures must be >= 1")
    if args.progress_every is not None and args.progress_every < 1:
        raise ValueError("--progress-every must be >= 1")
    if args.cache and args.replay:
        raise ValueError("--cache and --replay are exclusive")
    if args.ray_address and args.executor != "ray":
        raise ValueError("--ray-address needs --executor ray")
    if args.video and importlib.util.find_spec("imageio") is None:
        raise ValueError("--video needs imageio: pip install 'agc-vln[video]'")
    if args.executor == "ray" and importlib.util.find_spec("ray") is None:
        raise ValueError("--executor ray needs Ray: pip install 'agc-vln[ray]'")


def _check_methods(methods: tuple[str, ...], team_options: list[dict[str, Any]]) -> None:
    """Every method is a known team (or an importable ``module:function``) that takes
    the given options."""
    from agc_agents.team import check_team_options, list_teams

    known = list_teams()
    for m in methods:
        if m not in known and ":" not in m:
            raise ValueError(f"unknown method {m!r}; known: {', '.join(known)}")
        for options in team_options:
            try:
                check_team_options(m, options)
            except ValueError as e:
                raise ValueError(f"--methods {m} / --set team.*: {e}") from None


def _build_config(args: argparse.Namespace, variants=()) -> Any:
    from agc_agents.bench.batch import (
        DEFAULT_WALL_LIMIT_S,
        BenchConfig,
        check_episodes,
        default_out,
        suite_size,
    )
    from agc_agents.bench.remote import check_options
    from agc_agents.bench.runner import VLMSpec
    from agc_agents.vlm.breaker import DEFAULT_THRESHOLD as DEFAULT_BREAKER_THRESHOLD

    _check_counts(args)
    settings = route_settings(args.set)
    suite = args.suite
    if os.path.exists(suite):
        suite = str(Path(suite).resolve())
    episodes = parse_episodes(args.episodes)
    size = suite_size(suite)  # an unknown suite fails here, before anything is written
    if episodes is not None:
        check_episodes(episodes, size, args.suite)
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if not methods:
        raise ValueError("--methods is empty")
    _check_methods(
        methods, [{**settings["team"], **v.team_options} for v in variants] or [settings["team"]]
    )
    for model in {args.vlm, *(v.model for v in variants if v.model)}:
        check_options(model, settings["vlm"])
    for v in variants:  # an ablation's env values (e.g. altitudes) must be valid too
        from agc_env.config import EnvConfig

        EnvConfig.from_dict({**settings["env"], **v.env_options})
    vlm = VLMSpec(
        model=args.vlm,
        api_base=args.api_base,
        cache=str(Path(args.cache).resolve()) if args.cache else None,
        replay=str(Path(args.replay).resolve()) if args.replay else None,
        options=settings["vlm"],
    )
    timeout = DEFAULT_WALL_LIMIT_S if args.episode_timeout is None else args.episode_timeout
    return BenchConfig(
        out=args.out or default_out(),
        suite=suite,
        methods=methods,
        runs=args.runs,
        episodes=episodes,
        vlm=vlm,
        workers=args.workers,
        executor=args.executor,
        seed=args.seed,
        video=args.video,
        env_options=settings["env"],
        team_options=settings["team"],
        variants=tuple(variants),
        max_in_flight=args.max_in_flight,
        rpm=args.rpm,
        progress=not args.no_progress,
        ray_address=args.ray_address,
        figures=not args.no_figures,
        wall_limit_s=timeout or None,
        breaker_threshold=args.max_failures or DEFAULT_BREAKER_THRESHOLD,
        preflight=not args.no_preflight,
        progress_every=args.progress_every,
    )


def _print_result(report: Any, out: str) -> None:
    print()
    print(report.table)
    n_failed = sum(r["failed"] for r in report.attribution.values())
    if n_failed:
        from agc_agents.bench.report import attribution_markdown

        print()
        print("Failure attribution (jointly failed episodes):")
        print(attribution_markdown(report.attribution))
    if report.errors:
        print(f"\n{len(report.errors)} episode(s) failed; see {out}/summary.md", file=sys.stderr)
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"\nresults: {out}/summary.md, summary.csv, summary.json, episodes.jsonl")


def resume_command(argv: Sequence[str], out: str) -> str:
    """The command line that resumes a run: ``argv`` with ``--out`` set to ``out``."""
    args = list(argv)
    for i, a in enumerate(args):
        if a == "--out" and i + 1 < len(args):
            args[i + 1] = out
            break
        if a.startswith("--out="):
            args[i] = f"--out={out}"
            break
    else:
        args += ["--out", out]
    return shlex.join(["agc-vln", *args])


def cmd_bench(args: argparse.Namespace, variants=()) -> int:
    from agc_agents.bench.batch import run_benchmark
    from agc_agents.bench.records import ProtocolMismatch
    from agc_agents.bench.remote import PreflightError

    config = _config_from_args(args, variants)
    resume = resume_command(getattr(args, "argv", ["bench"]), config.out)
    print(f"agc-vln {args.command} -> {config.out}", file=sys.stderr)
    try:
        report = run_benchmark(config)
    except (ProtocolMismatch, PreflightError) as e:
        raise UsageError(str(e)) from None
    except KeyboardInterrupt:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C changes nothing now
        print(
            f"\ninterrupted; the records so far are kept. Resume with:\n  {resume}",
            file=sys.stderr,
        )
        return 130
    _print_result(report, config.out)
    if report.stopped:
        print(
            f"\nagc-vln {args.command}: stopped early: {report.stopped}\n"
            f"fix the cause, then resume with:\n  {resume}",
            file=sys.stderr,
        )
        return 3
    if report.errors and not any(s.episodes for s in report.summaries.values()):
        return 1
    return 3 if report.vlm_mostly_failed else 0


def cmd_ablate(args: argparse.Namespace) -> int:
    from agc_agents.bench.ablations import get_axis

    axis = get_axis(args.axis)
    text = args.models if args.axis == "backbone" else args.values
    values = [v.strip() for v in (text or "").split(",") if v.strip()] or None
    try:
        variants = axis.variants(values)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if args.methods is None:
        args.methods = ",".join(axis.methods)
    return cmd_bench(args, variants)


def cmd_report(args: argparse.Namespace) -> int:
    from agc_agents.bench.records import RunDir
    from agc_agents.bench.report import build_report

    dirs = [RunDir(d) for d in args.dir]
    for rd in dirs:
        if not rd.records_path.exists():
            print(f"agc-vln report: no {rd.records_path}", file=sys.stderr)
            return 1
    try:
        chosen = parse_episodes(args.trajectories) if args.trajectories else None
    except ValueError as e:
        raise UsageError(str(e)) from None
    for rd in dirs:
        report = build_report(rd.path, figures=not args.no_figures, trajectories=chosen)
        _print_result(report, str(rd.path))
    command = " ".join(["agc-vln", *sys.argv[1:]])
    if args.docs and len(dirs) == 1:
        publish_results(dirs[0].path, Path(args.docs), command)
    elif args.docs:
        publish_suites([rd.path for rd in dirs], Path(args.docs), command)
    return 0


def publish_results(run_dir: Path, doc: Path, command: str) -> None:
    """Copy a run's ``summary.md`` to ``doc`` (e.g. docs/results.md), its figures into
    ``<doc dir>/images/results/``, with a line saying which command made it."""
    import shutil

    figures = run_dir / "figures"
    target = doc.parent / "images" / "results"
    text = (run_dir / "summary.md").read_text("utf-8")
    if figures.is_dir():
        target.mkdir(parents=True, exist_ok=True)
        for f in sorted(figures.glob("*.png")):
            shutil.copy2(f, target / f.name)
        text = text.replace("](figures/", f"]({target.relative_to(doc.parent).as_posix()}/")
    header = (
        "# Results\n\n"
        f"Measured by this project, not copied from the paper. Generated by `{command}` "
        f"from the records of run `{run_dir.name}`; rerun the same command on a new run "
        "directory to refresh.\n\n"
    )
    body = text.split("\n", 1)[1] if text.startswith("# ") else text
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(header + body.lstrip("\n"), "utf-8")
    print(f"wrote {doc}", file=sys.stderr)


def publish_suites(
    run_dirs: Sequence[Path], doc: Path, command: str, notes: dict[str, str] | None = None
) -> None:
    """Write ``doc`` (e.g. docs/results.md) with one section per suite from the records
    of several run directories (:func:`~agc_agents.bench.report.suites_markdown`)."""
    from agc_agents.bench import published
    from agc_agents.bench.records import RunDir
    from agc_agents.bench.report import suites_markdown

    records = [r for d in run_dirs for r in RunDir(d).records()]
    names = ", ".join(f"`{os.path.relpath(d)}`" for d in run_dirs)
    header = (
        "# Results\n\n"
        f"Measured by this project, not copied from the paper. Generated by `{command}` "
        f"from the records of the runs {names}; rerun it on new run directories to "
        "refresh.\n\n"
        "Rates in percent of episodes; NE, time and path lengths in metres / sim seconds "
        f"as mean±std (sample std). Rows labelled *{published.LABEL}* are the paper's "
        f"numbers ({published.SOURCE}) on its Town10HD pairs, shown beside the `town10hd` "
        "suite only. `@search=...` rows are AGC-VLN with the UAV's sweep "
        "(`uav.search`, beyond the paper). Definitions: docs/metrics.md; the suites: "
        "docs/suites.md.\n\n"
    )
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(header + suites_markdown(records, notes), "utf-8")
    print(f"wrote {doc}", file=sys.stderr)


def cmd_episodes(args: argparse.Namespace) -> int:
    from agc_env.scenario import load_suite

    suite = load_suite(args.suite)
    for i, s in enumerate(suite):
        d = ((s.goal[0] - s.ugv_start[0]) ** 2 + (s.goal[1] - s.ugv_start[1]) ** 2) ** 0.5
        print(f"{i:3d}  {s.id:<16} {d:6.1f} m  {s.instruction}")
    return 0


def cmd_suite(args: argparse.Namespace) -> int:
    """``agc-vln suite make``: generate a suite file with the task generator."""
    from agc_env.scenario import SuiteError, make_suite, save_suite
    from agc_env.tasks import TaskError, knobs_for

    try:
        overrides = {}
        for item in args.set:
            key, sep, value = item.partition("=")
            if not sep or not key.strip():
                raise TaskError(f"--set wants KNOB=VALUE, got {item!r}")
            overrides[key.strip()] = parse_value(value)
        knobs = knobs_for(args.difficulty, **overrides)
        scenarios = make_suite(
            args.town,
            n=args.n,
            seed=args.seed,
            difficulty=args.difficulty,
            knobs=knobs,
            name=args.name or Path(args.out).stem,
            traffic=args.traffic,
        )
        generator = {
            "town": args.town,
            "difficulty": args.difficulty,
            "n": args.n,
            "seed": args.seed,
            "knobs": knobs.to_dict(),
        }
        save_suite(scenarios, args.out, generator=generator)
    except (SuiteError, TaskError) as e:
        raise UsageError(str(e)) from None
    road = sorted(s.properties["road_distance"] for s in scenarios)
    traffic = scenarios[0].traffic
    print(
        f"wrote {args.out}: {len(scenarios)} {args.difficulty} tasks on {args.town},"
        f" {road[0]:.0f}-{road[-1]:.0f} m by road (median {road[len(road) // 2]:.0f} m)"
        + (f", traffic {traffic.to_dict()}" if traffic is not None else "")
    )
    return 0


def cmd_town(args: argparse.Namespace) -> int:
    """``agc-vln town TOWN``: load a town and print its load report."""
    from agc_env.town import TownLoadError, load_town

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the report below says it all
            town = load_town(args.town, seed=args.seed)
    except TownLoadError as e:
        raise UsageError(str(e)) from None
    if town.report is None:
        x0, y0, x1, y1 = town.bounds
        print(f"{town.source or town.name}: generated, {x1 - x0:.0f} x {y1 - y0:.0f} m")
        return 0
    print(town.report.summary())
    for message in town.report.warnings:
        print(f"warning: {message}")
    return 0


def add_bench(sub: Any) -> None:
    from agc_agents.bench.batch import DEFAULT_METHODS

    p = sub.add_parser("bench", help="run methods x episodes x runs and print the table")
    _add_run_options(p, ",".join(DEFAULT_METHODS))
    p.set_defaults(func=cmd_bench)


def add_ablate(sub: Any) -> None:
    from agc_agents.bench.ablations import AXES

    axes = "; ".join(
        f"{a.name}: {a.description} ({', '.join(str(lv.label) for lv in a.levels) or 'given'};"
        f" methods {','.join(a.methods)})"
        for a in AXES.values()
    )
    p = sub.add_parser(
        "ablate",
        help="a sweep of one factor: " + ", ".join(AXES),
        description=f"Run the methods at each level of one factor. Axes: {axes}.",
    )
    p.add_argument("axis", choices=tuple(AXES))
    p.add_argument(
        "--values",
        default=None,
        help="comma-separated levels instead of the axis's own (altitude: metres; traffic: "
        "0, a density name or N cars and N pedestrians; search: none, spiral, lawnmower)",
    )
    p.add_argument(
        "--models", default=None, help="backbone: comma-separated model strings (offline allowed)"
    )
    _add_run_options(p, None)
    p.set_defaults(func=cmd_ablate)


def add_report(sub: Any) -> None:
    p = sub.add_parser("report", help="rebuild summary, tables and figures from records")
    p.add_argument(
        "dir", nargs="+", help="run directories (several: --docs has a section per suite)"
    )
    p.add_argument("--no-figures", action="store_true")
    p.add_argument(
        "--trajectories",
        default=None,
        help="episode indices to plot over the town (default: first of each method)",
    )
    p.add_argument(
        "--docs",
        default=None,
        metavar="PATH",
        help="also publish the summary as PATH (e.g. docs/results.md) with its figures",
    )
    p.set_defaults(func=cmd_report)


def add_episodes(sub: Any) -> None:
    p = sub.add_parser("episodes", help="list a suite's episodes")
    p.add_argument("--suite", default="town10hd")
    p.set_defaults(func=cmd_episodes)


def add_suite(sub: Any) -> None:
    p = sub.add_parser("suite", help="make a suite of tasks on any town")
    p.add_argument("action", choices=["make"])
    p.add_argument("town", help="town10hd, town01, procedural:SEED or an .xodr path")
    p.add_argument("--difficulty", choices=["easy", "medium", "hard"], default="easy")
    p.add_argument("-n", type=int, default=50, help="number of tasks (default 50)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="the suite .json to write")
    p.add_argument("--name", default=None, help="the suite's name (default: the file's)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KNOB=VALUE",
        help="override a task knob (agc_env.tasks.TaskKnobs), e.g. cars=[0,2]",
    )
    p.add_argument(
        "--traffic",
        default=None,
        metavar="DENSITY",
        help="the suite's traffic: off, light, moderate, heavy, N (N cars and N pedestrians)"
        " or CARS,PEDESTRIANS (default: none stored; the env's default, moderate, applies)",
    )
    p.set_defaults(func=cmd_suite)


def add_town(sub: Any) -> None:
    p = sub.add_parser("town", help="load a town and print what its import kept and dropped")
    p.add_argument("town", help="town10hd, town01, procedural:SEED or an .xodr path")
    p.add_argument("--seed", type=int, default=None, help="the dressing seed (default 0)")
    p.set_defaults(func=cmd_town)


def add_serve(sub: Any) -> None:
    # parsed by agc_agents.vlm.server itself (see main); listed here for --help
    sub.add_parser(
        "serve", help="OpenAI-compatible offline VLM server (agc-vln serve -h)", add_help=False
    )


SUBCOMMANDS: tuple[Callable[[Any], None], ...] = (
    add_bench,
    add_ablate,
    add_report,
    add_episodes,
    add_suite,
    add_town,
    add_serve,
)
"""The subcommands' parser builders, in ``--help`` order; add one to add a subcommand."""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="agc-vln",
        description="Air-ground collaborative VLN: benchmark, ablations, reports.",
        epilog="exit codes: 0 done, 1 every episode failed, 2 bad input or unusable model, "
        "3 stopped early or most VLM calls failed, 130 interrupted",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return ap


def _show_user_warnings() -> None:
    """Show the records' warnings as one line each on stderr (inside a
    ``catch_warnings`` block); other warnings as Python shows them."""
    from agc_agents.bench.records import CorruptRecordWarning

    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        if issubclass(category, CorruptRecordWarning):
            print(f"agc-vln: warning: {message}", file=sys.stderr)
        else:
            previous(message, category, filename, lineno, file, line)

    warnings.simplefilter("default", CorruptRecordWarning)
    warnings.showwarning = show


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] == "serve":
            from agc_agents.vlm.server import main as serve_main

            return int(serve_main(argv[1:]) or 0)
        ap = build_parser()
        args = ap.parse_args(argv)
        args.argv = argv
        with warnings.catch_warnings():  # restores the warning settings on exit
            _show_user_warnings()
            try:
                return int(args.func(args) or 0)
            except UsageError as e:
                print(f"agc-vln {args.command}: {e}", file=sys.stderr)
                return 2
    except KeyboardInterrupt:  # before a run started (a run prints how to resume)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        print("\nagc-vln: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
