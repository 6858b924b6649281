"""Workers that begin at once: the batch's shared state loaded in the parent, then forked.

A spawned worker starts a fresh interpreter: it imports the packages, parses and dresses
the town, builds the suite's scenarios and opens the town's raster before its first
episode can begin (seconds, once per worker). :func:`warm_up` does that work once in the
bench process, for the suites, cameras and teams of the batch; workers forked from it
(:func:`start_method`) inherit it, copy-on-write, and begin their first episode as fast
as any later one. Nothing here changes a result: the same caches a worker would fill
itself are filled earlier, in the parent.

Forking is only safe from a process that runs no other threads (a lock held by one of
them would stay held forever in the child), so ``"auto"`` forks only then and on
platforms that have ``fork``; anywhere else it spawns, as before.
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import threading
from collections.abc import Iterable
from typing import Any

AUTO = "auto"


def can_fork() -> bool:
    """Whether this process may fork workers: ``fork`` exists here and this process runs
    no thread but the main one."""
    return "fork" in mp.get_all_start_methods() and threading.active_count() == 1


def start_method(requested: str) -> str:
    """The start method for worker processes: ``"auto"`` is ``"fork"`` when
    :func:`can_fork`, else ``"spawn"``; any other value is used as it is."""
    if requested != AUTO:
        return requested
    return "fork" if can_fork() else "spawn"


def _env_key(spec: Any) -> tuple:
    return (spec.suite, repr(sorted(spec.env_options.items())))


def warm_up(specs: Iterable[Any]) -> list[str]:
    """Load, in this process, what the episodes of ``specs`` share: their teams' modules,
    their suites (towns and scenarios), and for each suite and env options one env with
    both cameras reset once (the town's raster and compiled scene, the cameras' state).
    Returns the problems met (an episode that needs the same thing meets them again and
    records them); never raises for them."""
    import agc_env
    from agc_agents.team import make_team

    problems: list[str] = []
    teams: set[tuple] = set()
    envs: set[tuple] = set()
    for spec in specs:
        team_key = (spec.team, spec.factory, repr(sorted(spec.team_options.items())))
        if team_key not in teams:
            teams.add(team_key)
            try:
                make_team(spec.team, vlm=None, factory=spec.factory, **spec.team_options)
            except Exception as e:  # the episodes record it
                problems.append(f"team {spec.team!r}: {type(e).__name__}: {e}")
        if _env_key(spec) in envs:
            continue
        envs.add(_env_key(spec))
        options = {
            **spec.env_options,
            "uav_camera.enabled": True,
            "ugv_camera.enabled": True,
        }
        try:
            env = agc_env.parallel_env(
                suite=spec.suite, episodes=spec.episode, seed=spec.seed, config_overrides=options
            )
            try:
                env.reset(seed=spec.seed)
            finally:
                env.close()
        except Exception as e:
            problems.append(f"suite {spec.suite!r}: {type(e).__name__}: {e}")
    # a child flushes its copy of these buffers when it exits: empty them first
    sys.stdout.flush()
    sys.stderr.flush()
    return problems
