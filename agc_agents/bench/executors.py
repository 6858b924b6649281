"""Running many episodes: serially, in local processes, in threads, or as Ray tasks.

Every executor calls ``fn(spec)`` for each spec and hands each finished
:class:`~agc_agents.bench.records.EpisodeRecord` to ``on_record`` in the calling process
(one writer, so lines never interleave). An episode that raises becomes an error record
(``spec.error_record(traceback_text)``) and the batch goes on; a worker process that dies
turns the episodes it may have been running into error records and the pool is rebuilt.

- ``processes``: a :class:`concurrent.futures.ProcessPoolExecutor` (CPU-bound offline
  runs; ``fn`` and the specs must pickle).
- ``threads``: a thread pool, for real-model runs whose episodes wait on the network;
  wrap the shared VLM client in :class:`LimitedClient` to bound the requests in flight
  and honour rate limits.
- ``ray``: Ray tasks (``pip install agc-vln[ray]``), imported only when asked for.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import multiprocessing as mp
import os
import re
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

import numpy as np

from agc_agents.bench.records import EpisodeRecord
from agc_agents.vlm.types import RateLimited, VLMClient, VLMReply

EXECUTORS = ("local", "processes", "threads", "serial", "ray")


class Spec(Protocol):
    def error_record(self, text: str) -> EpisodeRecord: ...


EpisodeFn = Callable[[Any], EpisodeRecord]
OnRecord = Callable[[EpisodeRecord], None]

_SECRET_ENV = re.compile(r"(KEY|TOKEN|SECRET|PASSWORD|CREDENTIAL)", re.I)
_SECRET_PATTERNS = (
    re.compile(r"\b(sk|rk|pk)-[A-Za-z0-9_\-]{12,}"),
    re.compile(r"\bAIza[0-9A-Za-z_\-]{20,}"),
    re.compile(r"(?i)(bearer\s+)[A-Za-z0-9._\-]{12,}"),
    re.compile(r"(?i)((api[_-]?key|token|secret)\s*[=:]\s*)['\"]?[^\s'\",]{8,}"),
)


def scrub(text: str) -> str:
    """``text`` with credential-looking strings and secret env values replaced."""
    for name, value in os.environ.items():
        if _SECRET_ENV.search(name) and value and len(value) >= 8:
            text = text.replace(value, f"<{name}>")
    for pat in _SECRET_PATTERNS:
        text = pat.sub(lambda m: (m.group(1) if m.lastindex else "") + "<redacted>", text)
    return text


def safe_call(fn: EpisodeFn, spec: Any) -> EpisodeRecord:
    """``fn(spec)``, or the spec's error record with the (scrubbed) traceback."""
    try:
        return fn(spec)
    except Exception:
        return spec.error_record(scrub(traceback.format_exc()))


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def run_serial(specs: Iterable[Any], fn: EpisodeFn, on_record: OnRecord) -> int:
    n = 0
    for spec in specs:
        on_record(safe_call(fn, spec))
        n += 1
    return n


def run_processes(
    specs: Iterable[Any],
    fn: EpisodeFn,
    on_record: OnRecord,
    workers: int,
    start_method: str = "spawn",
    initializer: Callable[[], None] | None = None,
) -> int:
    """Run in ``workers`` processes, at most ``2 * workers`` episodes queued at a time.

    When a worker dies, which in-flight episode killed it is unknown: those episodes are
    rerun one at a time in a one-process pool, where a crash is attributed for certain
    (an error record) and the others finish normally; then the parallel pool resumes.
    """
    if workers <= 1:
        return run_serial(specs, fn, on_record)
    ctx = mp.get_context(start_method)
    todo = collections.deque(specs)
    suspects: collections.deque[Any] = collections.deque()
    n = 0
    while todo or suspects:
        if suspects:
            n += _run_isolated(suspects, fn, on_record, ctx, initializer)
            continue
        pool = cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=initializer)
        pending: dict[cf.Future, Any] = {}
        broken = False
        try:
            while (todo and not broken) or pending:
                while todo and len(pending) < 2 * workers and not broken:
                    spec = todo.popleft()
                    try:
                        pending[pool.submit(safe_call, fn, spec)] = spec
                    except BrokenProcessPool:
                        todo.appendleft(spec)
                        broken = True
                if not pending:
                    break
                done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    spec = pending.pop(fut)
                    try:
                        rec = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        suspects.append(spec)
                        continue
                    except Exception:
                        rec = spec.error_record(scrub(traceback.format_exc()))
                    on_record(rec)
                    n += 1
        finally:
            pool.shutdown(wait=not broken, cancel_futures=True)
    return n


def _run_isolated(suspects, fn, on_record, ctx, initializer) -> int:
    """Run ``suspects`` one by one in a one-process pool (rebuilt after each crash)."""
    n = 0
    pool = None
    try:
        while suspects:
            spec = suspects.popleft()
            if pool is None:
                pool = cf.ProcessPoolExecutor(1, mp_context=ctx, initializer=initializer)
            try:
                rec = pool.submit(safe_call, fn, spec).result()
            except BrokenProcessPool:
                rec = spec.error_record("worker process died (killed or crashed) in this episode")
                pool.shutdown(wait=False, cancel_futures=True)
                pool = None
            except Exception:
                rec = spec.error_record(scrub(traceback.format_exc()))
            on_record(rec)
            n += 1
    finally:
        if pool is not None:
            pool.shutdown(wait=True)
    return n


def run_threads(specs: Iterable[Any], fn: EpisodeFn, on_record: OnRecord, workers: int) -> int:
    """Run in ``workers`` threads of this process (I/O-bound episodes)."""
    n = 0
    todo = collections.deque(specs)
    with cf.ThreadPoolExecutor(max(1, workers), thread_name_prefix="episode") as pool:
        pending: dict[cf.Future, Any] = {}
        while todo or pending:
            while todo and len(pending) < 2 * max(1, workers):
                spec = todo.popleft()
                pending[pool.submit(safe_call, fn, spec)] = spec
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                pending.pop(fut)
                on_record(fut.result())
                n += 1
    return n


def run_ray(
    specs: Iterable[Any],
    fn: EpisodeFn,
    on_record: OnRecord,
    workers: int,
    address: str | None = None,
) -> int:
    """Run as Ray tasks (one CPU each); connects to ``address`` or starts a local Ray.

    At most ``2 * workers`` tasks are in flight, so a huge batch does not flood the
    object store and finished records reach ``on_record`` as they come.
    """
    try:
        import ray
    except ImportError as e:  # pragma: no cover - depends on the install
        raise RuntimeError("--executor ray needs Ray: pip install 'agc-vln[ray]'") from e
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address:
            kwargs["address"] = address
        else:
            # a local instance sees the driver's modules, as spawned processes do
            kwargs["num_cpus"] = workers
            path = os.pathsep.join(p for p in sys.path if p)
            kwargs["runtime_env"] = {"env_vars": {"PYTHONPATH": path}}
        ray.init(**kwargs)
        started = True
    remote = ray.remote(num_cpus=1, max_retries=0)(safe_call)
    todo = collections.deque(specs)
    pending: dict[Any, Any] = {}
    n = 0
    try:
        while todo or pending:
            while todo and len(pending) < 2 * max(1, workers):
                spec = todo.popleft()
                pending[remote.remote(fn, spec)] = spec
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                spec = pending.pop(ref)
                try:
                    rec = ray.get(ref)
                except Exception:
                    rec = spec.error_record(scrub(traceback.format_exc()))
                on_record(rec)
                n += 1
    finally:
        if started:
            ray.shutdown()
    return n


def run_batch(
    specs: Iterable[Any],
    fn: EpisodeFn,
    on_record: OnRecord,
    executor: str = "processes",
    workers: int | None = None,
    ray_address: str | None = None,
    start_method: str = "spawn",
) -> int:
    """Run every spec with the named executor; returns the number of records produced."""
    workers = workers or default_workers()
    if executor in ("processes", "local"):
        return run_processes(specs, fn, on_record, workers, start_method)
    if executor == "threads":
        return run_threads(specs, fn, on_record, workers)
    if executor == "serial":
        return run_serial(specs, fn, on_record)
    if executor == "ray":
        return run_ray(specs, fn, on_record, workers, ray_address)
    raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")


class LimitedClient:
    """A VLM client shared by threads: at most ``max_in_flight`` requests at once, at
    most ``rpm`` requests per minute (None: unlimited), and rate-limited replies retried
    after a wait (``retry_after`` from the reply if it gives one, else exponential
    backoff), up to ``rate_limit_retries`` times."""

    def __init__(
        self,
        inner: VLMClient,
        max_in_flight: int = 4,
        rpm: float | None = None,
        rate_limit_retries: int = 3,
        backoff_s: float = 2.0,
        max_backoff_s: float = 60.0,
        sleep: Callable[[float], None] = time.sleep,
    ):
        if max_in_flight < 1:
            raise ValueError("max_in_flight must be >= 1")
        self.inner = inner
        self.model = inner.model
        self.max_in_flight = max_in_flight
        self.rpm = rpm
        self.rate_limit_retries = rate_limit_retries
        self.backoff_s = backoff_s
        self.max_backoff_s = max_backoff_s
        self._sleep = sleep
        self._sem = threading.BoundedSemaphore(max_in_flight)
        self._lock = threading.Lock()
        self._next_slot = 0.0
        self.in_flight = 0
        self.peak_in_flight = 0
        self.rate_limited = 0

    def _pace(self) -> None:
        if not self.rpm:
            return
        with self._lock:
            now = time.monotonic()
            slot = max(now, self._next_slot)
            self._next_slot = slot + 60.0 / self.rpm
        if slot > now:
            self._sleep(slot - now)

    def query(
        self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None
    ) -> VLMReply:
        attempt = 0
        while True:
            self._pace()
            with self._sem:
                with self._lock:
                    self.in_flight += 1
                    self.peak_in_flight = max(self.peak_in_flight, self.in_flight)
                try:
                    reply = self.inner.query(task, prompt, images, seed=seed)
                finally:
                    with self._lock:
                        self.in_flight -= 1
            if not isinstance(reply.error, RateLimited) or attempt >= self.rate_limit_retries:
                return reply
            with self._lock:
                self.rate_limited += 1
            wait = reply.extra.get("retry_after") if isinstance(reply.extra, dict) else None
            try:
                wait = float(wait) if wait is not None else None
            except (TypeError, ValueError):
                wait = None
            if wait is None:
                wait = min(self.max_backoff_s, self.backoff_s * 2**attempt)
            self._sleep(wait)
            attempt += 1

    def __getattr__(self, name: str) -> Any:
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
