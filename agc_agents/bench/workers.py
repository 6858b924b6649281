"""Benchmark worker processes that ignore Ctrl-C, die with their parent and stop on time.

Ctrl-C in a terminal sends SIGINT to the whole foreground process group, workers
included. A worker that took it would raise ``KeyboardInterrupt`` wherever it was (a
traceback on the terminal, a half-sent result, a lock left held), so workers ignore it
from their first instruction (they are started with SIGINT blocked, and ignore it before
unblocking): the parent alone decides, and stops them. A parent that is killed outright
(SIGKILL, the OOM killer) runs no cleanup, so each worker also watches its parent: on
Linux the kernel sends it SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)``),
and everywhere a watchdog thread exits the worker once its parent process is gone.

:class:`WorkerPool` runs one task at a time per worker over a pipe, so the parent always
knows which episode each worker holds: a worker that dies or overruns its wall-time
limit costs exactly that episode, and :meth:`WorkerPool.close` ends every worker within
a bounded time (SIGTERM, then SIGKILL).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import multiprocessing as mp
import multiprocessing.connection as mpc
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

PR_SET_PDEATHSIG = 1
WATCHDOG_INTERVAL_S = 0.5
STARTED = "agc-bench-worker:started"
"""What a worker sends when it begins a task."""
STARTUP_LIMIT_S = 300.0
"""How long a new worker may take to begin its first task before it counts as stuck."""
STOP_TIMEOUT_S = 2.0
"""How long :meth:`WorkerPool.close` waits for workers after SIGTERM before SIGKILL."""


def _set_parent_death_signal(sig: int) -> bool:
    """Ask the Linux kernel to send ``sig`` to this process when its parent dies."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int, interval: float) -> None:
    while True:
        time.sleep(interval)
        if os.getppid() != parent_pid:
            os._exit(1)  # orphaned: the parent is gone and nobody reads our results


def harden_worker(parent_pid: int, interval: float = WATCHDOG_INTERVAL_S) -> None:
    """Make the calling process a well-behaved worker of ``parent_pid``: SIGINT ignored,
    killed when the parent dies (PR_SET_PDEATHSIG on Linux, a watchdog thread anywhere)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):  # blocked since spawn (see Worker): now ignored
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    _set_parent_death_signal(signal.SIGKILL)
    if os.getppid() != parent_pid:  # the parent died before the death signal was armed
        os._exit(1)
    threading.Thread(
        target=_watch_parent, args=(parent_pid, interval), daemon=True, name="parent-watchdog"
    ).start()


def _worker_main(conn: Any, parent_pid: int, initializer: Callable[[], None] | None) -> None:
    harden_worker(parent_pid)
    if initializer is not None:
        initializer()
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        func, args = task
        try:
            conn.send(STARTED)  # the time limit counts from here, not from our start-up
            result = func(*args)
            conn.send(result)
        except (BrokenPipeError, OSError):
            return


@contextlib.contextmanager
def _sigint_blocked():
    """SIGINT blocked in this thread for the block (a Ctrl-C meanwhile is delivered after)."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


_NOTHING = object()


class Worker:
    """One worker process and the task it holds (``task`` is None when idle)."""

    def __init__(self, ctx: Any, initializer: Callable[[], None] | None, name: str):
        self.conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(
            target=_worker_main,
            args=(child, os.getpid(), initializer),
            name=name,
            daemon=True,
        )
        with _sigint_blocked():  # the child inherits the mask: no Ctrl-C while it starts
            self.process.start()
        child.close()
        self.task: Any = None
        self.begun = False
        self.started = 0.0

    @property
    def busy(self) -> bool:
        return self.task is not None

    def send(self, task: Any, func: Callable[..., Any], args: tuple) -> None:
        """Hand ``func(*args)`` to the worker; ``task`` is what the caller tracks it by.
        Raises if the call cannot be pickled (nothing is sent then)."""
        self.conn.send((func, args))
        self.task = task
        self.begun = False  # set by the worker's start notice
        self.started = time.monotonic()

    def elapsed(self) -> float:
        return time.monotonic() - self.started if self.busy else 0.0


class WorkerPool:
    """Up to ``size`` hardened worker processes, started on demand.

    The caller sends one task per idle worker (:meth:`idle`, :meth:`Worker.send`) and
    collects with :meth:`wait`, which reports each busy worker as ``("done", worker,
    result)``, ``("died", worker, exitcode)`` or ``("overdue", worker, seconds)``
    (running one task longer than ``time_limit_s``, counted from when the worker began it;
    the worker is killed). Dead and killed
    workers are replaced on the next :meth:`idle`.
    """

    def __init__(
        self,
        size: int,
        start_method: str = "spawn",
        initializer: Callable[[], None] | None = None,
        time_limit_s: float | None = None,
    ):
        if size < 1:
            raise ValueError("a worker pool needs at least one worker")
        self.size = size
        self.ctx = mp.get_context(start_method)
        self.initializer = initializer
        self.time_limit_s = time_limit_s
        self.workers: list[Worker] = []
        self._started = 0

    def idle(self, wanted: int) -> list[Worker]:
        """Idle workers, starting new ones (up to the pool size) until ``wanted`` are idle."""
        out = [w for w in self.workers if not w.busy]
        while len(out) < wanted and len(self.workers) < self.size:
            self._started += 1
            w = Worker(self.ctx, self.initializer, name=f"agc-bench-worker-{self._started}")
            self.workers.append(w)
            out.append(w)
        return out[:wanted]

    @property
    def busy(self) -> list[Worker]:
        return [w for w in self.workers if w.busy]

    def wait(self, timeout: float | None = None) -> list[tuple[str, Worker, Any]]:
        """Events of busy workers, waiting up to ``timeout`` s (None: until one happens)."""
        busy = self.busy
        if not busy:
            return []
        if self.time_limit_s is not None:
            left = min(self._limit(w) - w.elapsed() for w in busy)
            timeout = max(0.0, left) if timeout is None else max(0.0, min(timeout, left))
        handles = [w.conn for w in busy] + [w.process.sentinel for w in busy]
        ready = set(mpc.wait(handles, timeout))
        events = []
        for w in busy:
            if w.conn in ready or w.process.sentinel in ready:
                result = self._receive(w)
                if result is not _NOTHING:
                    events.append(("done", w, result))
                    continue
                if w.process.sentinel not in ready and w.process.is_alive():
                    continue  # only the start notice came
                w.process.join(0.5)
                events.append(("died", w, w.process.exitcode))
                self._discard(w)
            elif self.time_limit_s is not None and w.elapsed() >= self._limit(w):
                events.append(("overdue", w, w.elapsed()))
                self._discard(w)
        for kind, w, _ in events:
            if kind == "done":
                w.task = None
        return events

    def _limit(self, w: Worker) -> float:
        """The task's time limit; a worker still starting up (imports, under load) has at
        least :data:`STARTUP_LIMIT_S` to begin it."""
        assert self.time_limit_s is not None
        return self.time_limit_s if w.begun else max(self.time_limit_s, STARTUP_LIMIT_S)

    @staticmethod
    def _receive(w: Worker) -> Any:
        """The worker's result if one is in the pipe (a result sent just before the worker
        died is still there), noting start notices on the way; else ``_NOTHING``."""
        try:
            while w.conn.poll():
                msg = w.conn.recv()
                if isinstance(msg, str) and msg == STARTED:
                    w.started, w.begun = time.monotonic(), True
                    continue
                return msg
        except (EOFError, OSError):
            pass
        return _NOTHING

    def _discard(self, w: Worker) -> None:
        _stop([w], graceful=False)
        self.workers.remove(w)

    def close(self, graceful: bool = True) -> None:
        """End every worker: idle ones are asked to exit (``graceful``), the rest get
        SIGTERM and, after :data:`STOP_TIMEOUT_S`, SIGKILL. Returns within a few seconds."""
        workers, self.workers = self.workers, []
        _stop(workers, graceful)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close(graceful=exc[0] is None)


def _stop(workers: list[Worker], graceful: bool) -> None:
    for w in workers:
        if graceful and not w.busy:
            with contextlib.suppress(OSError, ValueError):
                w.conn.send(None)
        elif w.process.is_alive():
            w.process.terminate()
    deadline = time.monotonic() + STOP_TIMEOUT_S
    for w in workers:
        w.process.join(max(0.0, deadline - time.monotonic()))
    for w in workers:
        if w.process.is_alive():
            w.process.kill()
            w.process.join(1.0)
        w.conn.close()


def processes_in_session(sid: int) -> list[int]:
    """Live (non-zombie) processes of session ``sid`` (Linux ``/proc``; empty elsewhere):
    a run started with ``start_new_session=True`` has its pid as session id, so this
    lists whatever of it outlived it."""
    out = []
    try:
        entries = os.listdir("/proc")
    except OSError:
        return out
    for name in entries:
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as f:
                stat = f.read().decode("ascii", "replace")
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()
        if len(fields) > 3 and fields[0] != "Z" and int(fields[3]) == sid:
            out.append(int(name))
    return sorted(out)
