"""The harness's own failures, and the ``error_kind`` of an error record.

An episode that cannot produce a result becomes an error record (``status="error"``):
it counts for no metric and is rerun when the run is resumed. ``error_kind`` says why:

- ``exception``: the episode raised (a bug, a bad option); ``error`` holds the traceback.
- ``deadline``: it ran past its wall-time limit (:class:`EpisodeTimeout`).
- ``worker_died``: its worker process died (killed, out of memory, a crash in C code).
- ``vlm_unavailable``: most of its VLM calls failed in transport (no answer, refused,
  5xx, bad credentials): the episode measured the server, not the method.
- ``circuit_open``: the batch's circuit breaker was open (too many consecutive failed
  VLM calls); the batch stops.
- ``fatal``: something no later episode can get past (a corrupt VLM cache); the batch
  stops at once.
"""

from __future__ import annotations

ERROR_KINDS = ("exception", "deadline", "worker_died", "vlm_unavailable", "circuit_open", "fatal")
STOPPING_KINDS = frozenset({"circuit_open", "fatal"})
"""Error kinds after which no further episode is started."""


class EpisodeTimeout(Exception):
    """An episode ran past its wall-time limit."""

    kind = "deadline"


class BatchAbort(Exception):
    """Raised inside an episode when the whole batch must stop (see :data:`STOPPING_KINDS`)."""

    kind = "fatal"


class CircuitOpen(BatchAbort):
    """Too many consecutive VLM calls failed in transport; the message has the last error."""

    kind = "circuit_open"


def fatal_exceptions() -> tuple[type[BaseException], ...]:
    """Exception types that stop the batch: :class:`BatchAbort`, an unreadable VLM cache
    (SQLite's ``DatabaseError``, and the VLM layer's own cache error where it has one)."""
    import sqlite3

    types: list[type[BaseException]] = [BatchAbort, sqlite3.DatabaseError]
    try:
        from agc_agents.vlm import cache

        for name in ("CacheCorrupt", "CorruptCache", "CacheError"):
            t = getattr(cache, name, None)
            if isinstance(t, type) and issubclass(t, BaseException):
                types.append(t)
    except ImportError:  # pragma: no cover - the VLM layer is part of the package
        pass
    return tuple(types)


def error_kind_of(exc: BaseException) -> str:
    """The record's ``error_kind`` for an exception an episode raised."""
    kind = getattr(exc, "kind", None)
    if isinstance(exc, (EpisodeTimeout, BatchAbort)) and isinstance(kind, str):
        return kind
    if isinstance(exc, fatal_exceptions()):
        return "fatal"
    return "exception"
