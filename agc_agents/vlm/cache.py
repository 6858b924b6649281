"""An on-disk reply cache: record a run with a real model, replay it offline, bit for bit.

The key is a SHA-256 over the model string, the task, the prompt, every image's raw
bytes with its shape and dtype, the inner client's answer-changing parameters
(``cache_params()``: temperature, max_tokens, JPEG quality, ...) and the request's
sampling seed when one is given (a run replays its own draws). API keys and the
api_base are never part of a key or a row. A row stores the raw text, the parsed JSON,
usage, cost, the original latency and the error kind.

Only answers are stored: usable replies and the model's unusable ones (no JSON, bad
schema, a refusal, ...: replaying them reproduces the run). Failures of the transport
or the account (timeouts, rate limits, a bad key, an unknown model, an oversized reply)
are never stored, so a run with a broken key replays nothing against a working server.
Text is scrubbed of credentials (:func:`~agc_agents.vlm.redact.scrub`) before it is
written, and a reply longer than :data:`~agc_agents.vlm.parsing.MAX_REPLY_CHARS` is not
stored.

Modes: ``"off"`` (pass through), ``"rw"`` (serve hits, query and store misses),
``"replay"`` (serve hits as stored; a miss is a :class:`ReplayMiss` reply and nothing
is queried). SQLite in WAL mode with a busy timeout: safe for parallel worker processes
and threads sharing one file. A file that is not a readable cache raises
:class:`CacheError` naming it (at construction or on the query that finds it broken):
a batch should stop there rather than run every episode against it.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import threading
from pathlib import Path
from typing import Any

import numpy as np

from agc_agents.vlm.parsing import MAX_REPLY_CHARS
from agc_agents.vlm.redact import scrub
from agc_agents.vlm.types import (
    ANSWER_KINDS,
    ERROR_TYPES,
    ReplayMiss,
    VLMClient,
    VLMError,
    VLMReply,
    inner_cache_params,
)

MODES = ("off", "rw", "replay")

_COLUMNS = [
    "key",
    "model",
    "task",
    "raw",
    "parsed",
    "prompt_tokens",
    "completion_tokens",
    "cost_usd",
    "latency_s",
    "error_kind",
    "error_message",
    "extra",
]
_SCHEMA = """
CREATE TABLE IF NOT EXISTS replies (
    key TEXT PRIMARY KEY,
    model TEXT NOT NULL,
    task TEXT NOT NULL,
    raw TEXT NOT NULL,
    parsed TEXT,
    prompt_tokens INTEGER NOT NULL,
    completion_tokens INTEGER NOT NULL,
    cost_usd REAL NOT NULL,
    latency_s REAL NOT NULL,
    error_kind TEXT,
    error_message TEXT,
    extra TEXT NOT NULL
)
"""


class CacheError(RuntimeError):
    """The cache file cannot be used (corrupt, not a cache, unreadable). ``path`` names it."""

    def __init__(self, path: str, reason: str):
        super().__init__(path, reason)
        self.path = path
        self.reason = reason

    def __str__(self) -> str:
        return (
            f"VLM cache {self.path} is unusable ({self.reason}); move or delete it to start "
            "a new cache"
        )


def storable(reply: VLMReply) -> bool:
    """Whether a reply is an answer the cache keeps: usable, or the model's own unusable
    answer (an :data:`~agc_agents.vlm.types.ANSWER_KINDS` error), within the size cap."""
    if reply.error is not None and reply.error.kind not in ANSWER_KINDS:
        return False
    if reply.error is None and reply.parsed is None:
        return False
    return len(reply.raw) <= MAX_REPLY_CHARS


def cache_key(
    model: str, task: str, prompt: str, images: list[np.ndarray], params: dict[str, Any]
) -> str:
    """The hex SHA-256 identifying one request."""
    h = hashlib.sha256()
    head = {"model": model, "task": task, "prompt": prompt, "params": params}
    h.update(json.dumps(head, sort_keys=True, default=str).encode("utf-8"))
    for img in images:
        a = np.ascontiguousarray(img)
        h.update(f"|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class CachedClient:
    """A :class:`~agc_agents.vlm.types.VLMClient` that caches ``inner``'s replies.

    Args:
        inner: the client asked on a miss; it also gives ``model`` and, if it has one,
            ``cache_params()`` for the key (replay mode never calls its ``query``).
        path: the SQLite file (created with its parent directory).
        mode: ``"off"``, ``"rw"`` or ``"replay"``.
    """

    def __init__(self, inner: VLMClient, path: str | os.PathLike, mode: str = "rw"):
        if mode not in MODES:
            raise ValueError(f"cache mode must be one of {MODES}, got {mode!r}")
        self.inner = inner
        self.model = inner.model
        self.path = Path(path)
        self.mode = mode
        self.hits = 0
        self.misses = 0
        self._local = threading.local()
        if mode != "off":
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._sql("SELECT COUNT(*) FROM replies")  # a broken file fails here, named

    def _conn(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None or getattr(self._local, "pid", None) != os.getpid():
            conn = sqlite3.connect(str(self.path), timeout=60.0, isolation_level=None)
            try:
                conn.execute("PRAGMA busy_timeout = 60000")
                conn.execute("PRAGMA journal_mode = WAL")
                conn.execute("PRAGMA synchronous = NORMAL")
                conn.execute(_SCHEMA)
                self._check_columns(conn)
            except BaseException:
                conn.close()
                raise
            self._local.conn = conn
            self._local.pid = os.getpid()
        return conn

    @staticmethod
    def _check_columns(conn: sqlite3.Connection) -> None:
        have = [r[1] for r in conn.execute("PRAGMA table_info(replies)")]
        if have != _COLUMNS:
            raise sqlite3.DatabaseError(f"table 'replies' has columns {have}, not {_COLUMNS}")

    def _sql(self, statement: str, args: tuple = ()) -> list[tuple]:
        """Run one statement; a broken file becomes a :class:`CacheError` naming it."""
        try:
            return self._conn().execute(statement, args).fetchall()
        except sqlite3.OperationalError as e:
            if "locked" in str(e) or "busy" in str(e):
                raise CacheError(str(self.path), f"still locked after 60 s: {e}") from e
            raise CacheError(str(self.path), f"{type(e).__name__}: {e}") from e
        except sqlite3.DatabaseError as e:  # not a database, malformed, ...
            raise CacheError(str(self.path), f"{type(e).__name__}: {e}") from e

    def _params(self) -> dict[str, Any]:
        return inner_cache_params(self.inner)

    def key(self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None) -> str:
        """The cache key this request maps to (a seedless request keys as before seeds)."""
        params = self._params()
        if seed is not None:
            params["request_seed"] = int(seed)
        return cache_key(self.model, task, prompt, images, params)

    def __len__(self) -> int:
        if self.mode == "off":
            return 0
        return int(self._sql("SELECT COUNT(*) FROM replies")[0][0])

    def query(
        self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None
    ) -> VLMReply:
        """A stored reply (``cached=True``, ``latency_s=0``, the original latency in
        ``extra["latency_s_original"]``) or ``inner``'s, per the mode."""
        if self.mode == "off":
            return self.inner.query(task, prompt, images, seed=seed)
        key = self.key(task, prompt, images, seed)
        rows = self._sql(
            "SELECT raw, parsed, prompt_tokens, completion_tokens, cost_usd, latency_s, "
            "error_kind, error_message, extra FROM replies WHERE key = ?",
            (key,),
        )
        row = rows[0] if rows else None
        if row is not None and (row[6] is None or row[6] in ANSWER_KINDS):
            self.hits += 1
            return self._reply(task, row)
        # (a row holding anything else was left by an older version: never served)
        self.misses += 1
        if self.mode == "replay":
            return VLMReply(
                task=task,
                model=self.model,
                error=ReplayMiss(
                    f"replay-only cache {self.path} has no stored reply for this {task!r} "
                    f"request to {self.model!r} (key {key[:12]}): the prompt, images or "
                    "parameters differ from the recorded run, or it was never recorded "
                    "(record with mode='rw')"
                ),
            )
        reply = self.inner.query(task, prompt, images, seed=seed)
        if storable(reply):
            self._store(key, reply)
        return reply

    def _store(self, key: str, r: VLMReply) -> None:
        extra = {k: v for k, v in r.extra.items() if _jsonable(v)}
        self._sql(
            "INSERT OR REPLACE INTO replies VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                key,
                r.model or self.model,
                r.task,
                scrub(r.raw),
                None if r.parsed is None else json.dumps(r.parsed),
                int(r.prompt_tokens),
                int(r.completion_tokens),
                float(r.cost_usd),
                float(r.latency_s),
                None if r.error is None else r.error.kind,
                None if r.error is None else scrub(str(r.error)),
                scrub(json.dumps(extra, sort_keys=True)),
            ),
        )

    def _reply(self, task: str, row: tuple) -> VLMReply:
        raw, parsed, pt, ct, cost, lat, kind, msg, extra = row
        error = None
        if kind is not None:
            error = ERROR_TYPES.get(kind, VLMError)(msg or kind, raw)
        try:
            ex = json.loads(extra)
            parsed = None if parsed is None else json.loads(parsed)
        except (TypeError, ValueError) as e:
            raise CacheError(str(self.path), f"a row does not decode: {e}") from e
        ex["latency_s_original"] = lat
        return VLMReply(
            task=task,
            parsed=parsed,
            raw=raw,
            latency_s=0.0,
            prompt_tokens=pt,
            completion_tokens=ct,
            cost_usd=cost,
            error=error,
            model=self.model,
            cached=True,
            extra=ex,
        )

    def close(self) -> None:
        conn = getattr(self._local, "conn", None)
        if conn is not None:
            conn.close()
            self._local.conn = None


def _jsonable(v: Any) -> bool:
    try:
        json.dumps(v)
        return True
    except (TypeError, ValueError):
        return False
