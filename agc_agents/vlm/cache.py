"""An on-disk reply cache: record a run with a real model, replay it offline, bit for bit.

The key is a SHA-256 over the model string, the task, the prompt, every image's raw
bytes with its shape and dtype, the inner client's answer-changing parameters
(``cache_params()``: temperature, max_tokens, JPEG quality, ...) and the request's
sampling seed when one is given (a run replays its own draws). API keys and the
api_base are never part of a key or a row. A row stores the raw text, the parsed JSON,
usage, cost, the original latency and the error kind.

Modes: ``"off"`` (pass through), ``"rw"`` (serve hits, query and store misses; a stored
transport failure such as a timeout is re-queried, not served), ``"replay"`` (serve hits
as stored, failures included; a miss is a :class:`ReplayMiss` reply and nothing is
queried). SQLite in WAL mode with a busy timeout: safe for parallel worker processes
and threads sharing one file.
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

from agc_agents.vlm.types import (
    ERROR_TYPES,
    TRANSIENT_KINDS,
    ReplayMiss,
    VLMClient,
    VLMError,
    VLMReply,
)

MODES = ("off", "rw", "replay")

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
            self._conn()

    def _conn(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None or getattr(self._local, "pid", None) != os.getpid():
            conn = sqlite3.connect(str(self.path), timeout=60.0, isolation_level=None)
            conn.execute("PRAGMA busy_timeout = 60000")
            conn.execute("PRAGMA journal_mode = WAL")
            conn.execute("PRAGMA synchronous = NORMAL")
            conn.execute(_SCHEMA)
            self._local.conn = conn
            self._local.pid = os.getpid()
        return conn

    def _params(self) -> dict[str, Any]:
        fn = getattr(self.inner, "cache_params", None)
        return dict(fn()) if callable(fn) else {}

    def key(self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None) -> str:
        """The cache key this request maps to (a seedless request keys as before seeds)."""
        params = self._params()
        if seed is not None:
            params["request_seed"] = int(seed)
        return cache_key(self.model, task, prompt, images, params)

    def __len__(self) -> int:
        if self.mode == "off":
            return 0
        return int(self._conn().execute("SELECT COUNT(*) FROM replies").fetchone()[0])

    def query(
        self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None
    ) -> VLMReply:
        """A stored reply (``cached=True``, ``latency_s=0``, the original latency in
        ``extra["latency_s_original"]``) or ``inner``'s, per the mode."""
        if self.mode == "off":
            return self.inner.query(task, prompt, images, seed=seed)
        key = self.key(task, prompt, images, seed)
        row = (
            self._conn()
            .execute(
                "SELECT raw, parsed, prompt_tokens, completion_tokens, cost_usd, latency_s, "
                "error_kind, error_message, extra FROM replies WHERE key = ?",
                (key,),
            )
            .fetchone()
        )
        if row is not None and (self.mode == "replay" or row[6] not in TRANSIENT_KINDS):
            self.hits += 1
            return self._reply(task, row)
        if self.mode == "replay":
            self.misses += 1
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
        self.misses += 1
        reply = self.inner.query(task, prompt, images, seed=seed)
        self._store(key, reply)
        return reply

    def _store(self, key: str, r: VLMReply) -> None:
        extra = {k: v for k, v in r.extra.items() if _jsonable(v)}
        self._conn().execute(
            "INSERT OR REPLACE INTO replies VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                key,
                r.model or self.model,
                r.task,
                r.raw,
                None if r.parsed is None else json.dumps(r.parsed),
                int(r.prompt_tokens),
                int(r.completion_tokens),
                float(r.cost_usd),
                float(r.latency_s),
                None if r.error is None else r.error.kind,
                None if r.error is None else str(r.error),
                json.dumps(extra, sort_keys=True),
            ),
        )

    def _reply(self, task: str, row: tuple) -> VLMReply:
        raw, parsed, pt, ct, cost, lat, kind, msg, extra = row
        error = None
        if kind is not None:
            error = ERROR_TYPES.get(kind, VLMError)(msg or kind, raw)
        ex = json.loads(extra)
        ex["latency_s_original"] = lat
        return VLMReply(
            task=task,
            parsed=None if parsed is None else json.loads(parsed),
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
