"""Running many episodes: serially, in local processes, in threads, or as Ray tasks.

Every executor calls ``fn(spec)`` for each spec and hands each finished
:class:`~agc_agents.bench.records.EpisodeRecord` to ``on_record`` in the calling process
(one writer, so lines never interleave). An episode that raises becomes an error record
(``spec.error_record(traceback_text, kind)``, see :mod:`agc_agents.bench.errors`) and the
batch goes on; a worker process that dies costs the one episode it was running.

- ``processes``: hardened worker processes (:mod:`agc_agents.bench.workers`: they ignore
  Ctrl-C and die with the parent) for CPU-bound offline runs; ``fn`` and the specs must
  pickle.
- ``threads``: daemon threads, for real-model runs whose episodes wait on the network;
  share one :class:`~agc_agents.bench.remote.LimitedClient` to bound the requests in
  flight.
- ``ray``: Ray tasks (``pip install agc-vln[ray]``), imported only when asked for.

Every executor asks ``should_stop()`` between episodes (the batch's circuit breaker) and
ends its workers within a few seconds when interrupted.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import os
import queue
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from typing import Any, Protocol

from agc_agents.bench.errors import error_kind_of
from agc_agents.bench.records import EpisodeRecord
from agc_agents.bench.workers import WorkerPool
from agc_agents.vlm.redact import scrub

EXECUTORS = ("local", "processes", "threads", "serial", "ray")
STOP_GRACE_S = 5.0
"""Once a batch is told to stop, how long episodes in flight get to finish."""


class Spec(Protocol):
    def error_record(self, text: str, kind: str = "exception") -> EpisodeRecord: ...


EpisodeFn = Callable[[Any], EpisodeRecord]
OnRecord = Callable[[EpisodeRecord], None]
StopFn = Callable[[], bool]


def _never() -> bool:
    return False


def safe_call(fn: EpisodeFn, spec: Any) -> EpisodeRecord:
    """``fn(spec)``, or the spec's error record with the (scrubbed) traceback and the
    error kind (:func:`agc_agents.bench.errors.error_kind_of`)."""
    try:
        return fn(spec)
    except Exception as e:
        return spec.error_record(scrub(traceback.format_exc()), kind=error_kind_of(e))


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def image_threads(workers: int) -> int:
    """Threads each of ``workers`` worker processes gives the image library (cv2): its
    share of the cores, at least one. Workers that fill the cores gain nothing from
    cv2's own thread pool, which only adds hand-offs between threads (processor time)."""
    return max(1, default_workers() // max(1, workers))


def _start_worker(threads: int | None, initializer: Callable[[], None] | None) -> None:
    """A worker's start: cv2 on ``threads`` threads (the same pixels on any number; None:
    as inherited), then the caller's ``initializer``."""
    if threads is not None:
        _set_image_threads(threads)
    if initializer is not None:
        initializer()


@contextlib.contextmanager
def _image_threads(threads: int):
    """cv2 on ``threads`` threads in this process for the block, then as it was.

    A forked worker must inherit the setting rather than make it: cv2's thread pool in
    the child is a copy of the parent's, whose threads the child does not have, and
    resizing it there waits for them forever. So a forking parent sets it while it
    forks (its pool's threads are real), and only a spawned worker sets its own."""
    before = _set_image_threads(threads)
    try:
        yield
    finally:
        if before is not None:
            _set_image_threads(before)


def _set_image_threads(threads: int) -> int | None:
    """cv2 on ``threads`` threads; returns the count before (None without cv2)."""
    try:
        import cv2
    except ImportError:  # (cv2 is a core dependency; a stripped install still runs)
        return None
    before = cv2.getNumThreads()
    cv2.setNumThreads(threads)
    return before


def conditions(spec: Any) -> Any:
    """What an episode's conditions are drawn from: its suite, seed and env options (the
    appearance, the traffic, the repainted vehicles); None for a spec without a seed.
    A worker that runs episodes of the same conditions one after the other reuses what
    it built for them (the raster lit by that light, the re-lit scene, the shadows)."""
    seed = getattr(spec, "seed", None)
    if seed is None:
        return None
    options = getattr(spec, "env_options", None) or {}
    return (getattr(spec, "suite", None), seed, repr(sorted(options.items(), key=repr)))


def take_next(todo: collections.deque, last: Any, held: set) -> Any:
    """Take from ``todo`` the spec for a worker whose last episode had conditions
    ``last``, while busy workers hold the conditions ``held``: the first of the same
    conditions, else the first of conditions no busy worker holds, else the first."""
    if last is not None:
        for i, spec in enumerate(todo):
            if conditions(spec) == last:
                del todo[i]
                return spec
    for i, spec in enumerate(todo):
        if conditions(spec) not in held:
            del todo[i]
            return spec
    return todo.popleft()


def run_serial(
    specs: Iterable[Any],
    fn: EpisodeFn,
    on_record: OnRecord,
    should_stop: StopFn = _never,
) -> int:
    """Run in this process, one episode after the other."""
    n = 0
    for spec in specs:
        if should_stop():
            break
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
    should_stop: StopFn = _never,
    time_limit_s: float | None = None,
) -> int:
    """Run in ``workers`` processes (:class:`~agc_agents.bench.workers.WorkerPool`), one
    episode per worker at a time, so a worker that dies costs exactly its episode (an
    error record) and a fresh worker takes its place. ``time_limit_s``: a worker still on
    one episode after that many seconds is killed and the episode recorded as overdue.

    Workers ignore Ctrl-C and die with this process; on ``KeyboardInterrupt`` (or any
    exception from ``on_record``) every worker is ended within a few seconds. Each
    worker runs cv2 on its share of the cores (:func:`image_threads`), then
    ``initializer``. An idle worker takes the next episode of the conditions it ran last,
    else of conditions no other worker is on (:func:`take_next`): the default bench's
    five methods of a seed then share one worker's per-conditions work.
    """
    if workers <= 1 and time_limit_s is None:
        return run_serial(specs, fn, on_record, should_stop)
    todo = collections.deque(specs)
    n = 0
    last: dict[Any, Any] = {}  # worker -> conditions of its last episode
    size = max(1, min(workers, len(todo)))
    threads = image_threads(size)
    forked = start_method == "fork"
    start = functools.partial(_start_worker, None if forked else threads, initializer)
    with _image_threads(threads) if forked else contextlib.nullcontext():
        pool = WorkerPool(size, start_method, start, time_limit_s)
        stop_at: float | None = None
        try:
            while True:
                if stop_at is None and should_stop():
                    stop_at = time.monotonic() + STOP_GRACE_S
                if stop_at is None:
                    for w in pool.idle(len(todo)):
                        held = {conditions(b.task) for b in pool.busy}
                        spec = take_next(todo, last.get(w), held)
                        last[w] = conditions(spec)
                        try:
                            w.send(spec, safe_call, (fn, spec))
                        except Exception:  # the call does not pickle: that episode's error
                            on_record(spec.error_record(scrub(traceback.format_exc())))
                            n += 1
                if not pool.busy:
                    break
                timeout = None if stop_at is None else max(0.0, stop_at - time.monotonic())
                if stop_at is not None and timeout == 0.0:
                    break  # in-flight episodes past the grace period are dropped (rerun on resume)
                for kind, w, value in pool.wait(timeout):
                    spec = w.task
                    if kind == "done":
                        rec = value
                    elif kind == "died":
                        rec = spec.error_record(
                            f"worker process died (exit code {value}) in this episode: killed, "
                            "out of memory or crashed",
                            kind="worker_died",
                        )
                    else:
                        rec = spec.error_record(
                            f"episode exceeded its wall-time limit of {time_limit_s:.0f} s "
                            f"({value:.0f} s); its worker was killed",
                            kind="deadline",
                        )
                    on_record(rec)
                    n += 1
        except BaseException:
            pool.close(graceful=False)
            raise
        pool.close(graceful=True)
        return n


def run_threads(
    specs: Iterable[Any],
    fn: EpisodeFn,
    on_record: OnRecord,
    workers: int,
    should_stop: StopFn = _never,
) -> int:
    """Run in ``workers`` daemon threads of this process (I/O-bound episodes).

    Daemon threads, so that an interrupted batch exits at once instead of waiting for
    episodes blocked on the network; records are handed to ``on_record`` by the calling
    thread only.
    """
    tasks: queue.SimpleQueue[Any] = queue.SimpleQueue()
    for spec in specs:
        tasks.put(spec)
    total = tasks.qsize()
    results: queue.SimpleQueue[EpisodeRecord] = queue.SimpleQueue()
    halt = threading.Event()

    def work() -> None:
        while not halt.is_set():
            try:
                spec = tasks.get_nowait()
            except queue.Empty:
                return
            results.put(safe_call(fn, spec))

    for i in range(max(1, min(workers, total))):
        threading.Thread(target=work, name=f"episode-{i}", daemon=True).start()
    n = 0
    stop_at: float | None = None
    started = total
    try:
        while n < started:
            if stop_at is None and should_stop():
                halt.set()
                stop_at = time.monotonic() + STOP_GRACE_S
                started = total - tasks.qsize()  # episodes already taken by a thread
            if stop_at is not None and time.monotonic() >= stop_at:
                break
            try:
                rec = results.get(timeout=0.2)
            except queue.Empty:
                continue
            on_record(rec)
            n += 1
    finally:
        halt.set()
    return n


def run_ray(
    specs: Iterable[Any],
    fn: EpisodeFn,
    on_record: OnRecord,
    workers: int,
    address: str | None = None,
    should_stop: StopFn = _never,
) -> int:
    """Run as Ray tasks (one CPU each); connects to ``address`` or starts a local Ray.

    At most ``2 * workers`` tasks are in flight, so a huge batch does not flood the
    object store and finished records reach ``on_record`` as they come. On an interrupt
    the tasks in flight are cancelled and a Ray started here is shut down.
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
            # a new local instance ("local": never an existing cluster found on this
            # machine), seeing the driver's modules as spawned processes do
            kwargs["address"] = "local"
            kwargs["num_cpus"] = workers
            path = os.pathsep.join(p for p in sys.path if p)
            kwargs["runtime_env"] = {"env_vars": {"PYTHONPATH": path}}
        ray.init(**kwargs)
        started = True
    remote = ray.remote(num_cpus=1, max_retries=0)(safe_call)
    todo = collections.deque(specs)
    pending: dict[Any, Any] = {}
    n = 0
    stop_at: float | None = None
    try:
        while (todo and stop_at is None) or pending:
            if stop_at is None and should_stop():
                stop_at = time.monotonic() + STOP_GRACE_S
            while todo and stop_at is None and len(pending) < 2 * max(1, workers):
                spec = todo.popleft()
                pending[remote.remote(fn, spec)] = spec
            timeout = None if stop_at is None else max(0.0, stop_at - time.monotonic())
            if stop_at is not None and timeout == 0.0:
                break
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=timeout)
            for ref in ready:
                spec = pending.pop(ref)
                try:
                    rec = ray.get(ref)
                except Exception as e:
                    kind = "worker_died" if type(e).__name__ == "WorkerCrashedError" else None
                    text = scrub(traceback.format_exc())
                    rec = spec.error_record(text, kind=kind) if kind else spec.error_record(text)
                on_record(rec)
                n += 1
    finally:
        for ref in pending:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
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
    should_stop: StopFn = _never,
    time_limit_s: float | None = None,
) -> int:
    """Run every spec with the named executor; returns the number of records produced.

    ``should_stop()`` is asked between episodes: once it is true no episode is started,
    those in flight get :data:`STOP_GRACE_S` to finish, the rest are dropped (a resume
    reruns them). ``time_limit_s`` is the process executor's hard per-episode limit.
    """
    workers = workers or default_workers()
    if executor in ("processes", "local"):
        return run_processes(
            specs, fn, on_record, workers, start_method, None, should_stop, time_limit_s
        )
    if executor == "threads":
        return run_threads(specs, fn, on_record, workers, should_stop)
    if executor == "serial":
        return run_serial(specs, fn, on_record, should_stop)
    if executor == "ray":
        return run_ray(specs, fn, on_record, workers, ray_address, should_stop)
    raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
