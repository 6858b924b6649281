"""The harness's own failures, and the ``error_kind`` of an error record.

An episode that cannot produce a result becomes an error record (``status="error"``):
it counts for no metric and is rerun when the run is resumed. ``error_kind`` says why:

- ``exception``: the episode raised (a bug, a bad option); ``error`` holds the traceback.
- ``deadline``: it ran past its wall-time limit (:class:`EpisodeTimeout`).
- ``worker_died``: its worker process died (killed, out of memory, a crash in C code).
- ``vlm_unavailable``: most of its VLM calls failed in transport (no answer, refused,
  5xx, bad credentials): the episode measured the server, not the method.
- ``circuit_open``: the batch's circuit breaker was open (too many VLM calls in a row got
  no answer, :class:`agc_agents.vlm.CircuitOpen`); the batch stops.
- ``fatal``: something no later episode can get past (a corrupt VLM cache); the batch
  stops at once.
"""

from __future__ import annotations

ERROR_KINDS = ("exception", "deadline", "worker_died", "vlm_unavailable", "circuit_open", "fatal")
STOPPING_KINDS = frozenset({"circuit_open", "fatal"})
"""Error kinds after which no further episode is started."""


class EpisodeTimeout(Exception):
    """An episode ran past its wall-time limit."""


def fatal_exceptions() -> tuple[type[BaseException], ...]:
    """Exception types after which no episode can succeed: an unusable VLM cache (the VLM
    layer's :class:`~agc_agents.vlm.CacheError`, or SQLite's own error)."""
    import sqlite3

    from agc_agents.vlm.cache import CacheError

    return (CacheError, sqlite3.DatabaseError)


def error_kind_of(exc: BaseException) -> str:
    """The record's ``error_kind`` for an exception an episode raised."""
    from agc_agents.vlm.breaker import CircuitOpen

    if isinstance(exc, EpisodeTimeout):
        return "deadline"
    if isinstance(exc, CircuitOpen):
        return "circuit_open"
    if isinstance(exc, fatal_exceptions()):
        return "fatal"
    return "exception"
