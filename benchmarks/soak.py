"""Reliability soak tests: the long parts of the reliability suite, results in
docs/reliability.md (one section per part, between its markers).

    python benchmarks/soak.py interrupts          # Ctrl-C of a real bench, 10 times
    python benchmarks/soak.py interrupts --trials 3 --no-write
    python benchmarks/soak.py env                 # 10,000 resets, 2,000 create/close cycles
    python benchmarks/soak.py env --resets 500 --cycles 100 --no-write

Each part is a ``<name>_section(args) -> markdown`` function registered in
:data:`SECTIONS`; the fast versions of the same checks are in ``tests/``.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from env_speed import rss_mb  # noqa: E402
from perf_doc import machine, write_section  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "reliability.md"
HEADER = """# Reliability

Measured by `benchmarks/soak.py` (the long parts of the reliability suite; the fast parts
are tests under `tests/`). Each section names the command that produced it.
"""


# -- interrupts: Ctrl-C of the whole process group of `agc-vln bench` --------------------------


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def interrupt_trial(out: Path, delay_s: float, bound_s: float) -> dict:
    """Start ``agc-vln bench`` (2 worker processes) as its own process group, wait until
    both workers run and ``delay_s`` more, send SIGINT to the group as a terminal's Ctrl-C
    does, and observe."""
    from agc_agents.bench.workers import processes_in_session

    cmd = [sys.executable, "-m", "agc_agents.cli", "bench", "--methods", "agc-vln"]
    cmd += ["--episodes", "0-7", "--runs", "1", "--workers", "2", "--no-figures"]
    cmd += ["--out", str(out)]
    proc = subprocess.Popen(
        cmd,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # a job started in the background by a script inherits SIGINT ignored; a terminal's
        # foreground job has it at its default, which is what this measures
        preexec_fn=_default_sigint,
    )
    t_start = time.monotonic()
    while len(processes_in_session(proc.pid)) < 3 and proc.poll() is None:
        if time.monotonic() - t_start > 300:
            break
        time.sleep(0.05)  # until both workers run (they load the town, then episodes start)
    workers_after = time.monotonic() - t_start
    time.sleep(delay_s)
    os.killpg(proc.pid, signal.SIGINT)
    t0 = time.monotonic()
    hang = False
    try:
        _, err = proc.communicate(timeout=bound_s)
    except subprocess.TimeoutExpired:
        hang = True
        dump = subprocess.run(["py-spy", "dump", "--pid", str(proc.pid)], capture_output=True)
        print(dump.stdout.decode(errors="replace")[-4000:], file=sys.stderr)
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
    took = time.monotonic() - t0
    time.sleep(1.0)  # let the kernel deliver death signals to orphans
    left = processes_in_session(proc.pid)
    if left:
        os.killpg(proc.pid, signal.SIGKILL)
    path = out / "episodes.jsonl"
    lines = path.read_text().splitlines() if path.exists() else []
    import json

    intact = True
    for line in lines:
        try:
            json.loads(line)
        except ValueError:
            intact = False
    return {
        "workers_after_s": workers_after,
        "delay_s": delay_s,
        "exit_s": took,
        "code": proc.returncode,
        "hang": hang,
        "leftover": len(left),
        "resume_lines": err.count("Resume with:"),
        "tracebacks": err.count("Traceback"),
        "records": len(lines),
        "intact": intact,
    }


def interrupts_section(args: argparse.Namespace) -> str:
    trials = []
    with tempfile.TemporaryDirectory(prefix="soak-interrupts-") as tmp:
        for i in range(args.trials):
            # spread the moment over the workers' start-up and their first episodes
            delay = (i * 7 % 10) * 0.8
            load = os.getloadavg()[0]
            t = interrupt_trial(Path(tmp) / f"t{i}", delay, args.bound)
            t["load"] = load
            trials.append(t)
            print(t, file=sys.stderr)
    exits = sorted(t["exit_s"] for t in trials)
    hangs = sum(t["hang"] for t in trials)
    leftover = sum(t["leftover"] for t in trials)
    rows = [
        "## Ctrl-C of `agc-vln bench` (`python benchmarks/soak.py interrupts`)",
        "",
        f"Machine: {machine()}. Each trial starts `agc-vln bench --methods agc-vln "
        "--episodes 0-7 --runs 1 --workers 2` as its own process group, waits until both "
        "worker processes run and then 0-7 s more (spread over the workers' start-up and "
        "their first episodes), sends SIGINT "
        "to the whole group (what Ctrl-C in a terminal does: the workers get it too), and "
        f"waits up to {args.bound:.0f} s for the exit; then it lists the processes left in "
        "the session. 1-minute load average at each trial's start in the last column.",
        "",
        f"**{len(trials)} trials: {hangs} hangs, {leftover} leftover processes; exit after "
        f"SIGINT median {exits[len(exits) // 2]:.2f} s, max {exits[-1]:.2f} s.**",
        "",
        "| trial | workers up after (s) | SIGINT after that (s) | exit after SIGINT (s) "
        "| exit code | hang | leftover processes | 'Resume with' lines | tracebacks "
        "| records kept | records parse | load |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for i, t in enumerate(trials):
        rows.append(
            f"| {i} | {t['workers_after_s']:.1f} | {t['delay_s']:.1f} | {t['exit_s']:.2f} "
            f"| {t['code']} | "
            f"{'yes' if t['hang'] else 'no'} | {t['leftover']} | {t['resume_lines']} | "
            f"{t['tracebacks']} | {t['records']} | {'yes' if t['intact'] else 'NO'} | "
            f"{t['load']:.1f} |"
        )
    return "\n".join(rows)


# -- memory traces (env) ---------------------------------------------------------------------


def load() -> str:
    """The 1-, 5- and 15-minute load averages."""
    return ", ".join(f"{x:.1f}" for x in os.getloadavg())


@dataclass
class RssTrace:
    """Resident memory sampled along a loop of ``total`` iterations.

    The first ``warmup`` iterations fill the process's bounded caches (towns, rasters,
    suites, draw lists); "flat" compares the rest against the RSS at the warm-up's end.
    """

    total: int
    warmup: int
    samples: list[tuple[int, float]]
    seconds: float = 0.0

    @classmethod
    def run(cls, total: int, warmup: int, body: Callable[[int], None], every: int) -> RssTrace:
        trace = cls(total, warmup, [(0, rss_mb())])
        t0 = time.perf_counter()
        for i in range(total):
            body(i)
            if (i + 1) % every == 0 or i + 1 in (warmup, total):
                trace.samples.append((i + 1, rss_mb()))
        trace.seconds = time.perf_counter() - t0
        return trace

    @property
    def base(self) -> float:
        return next(r for i, r in self.samples if i >= self.warmup)

    @property
    def end(self) -> float:
        return self.samples[-1][1]

    @property
    def spread(self) -> float:
        """Max minus min RSS after the warm-up, MB."""
        after = [r for i, r in self.samples if i >= self.warmup]
        return max(after) - min(after)

    @property
    def growth(self) -> float:
        """Max RSS after the warm-up minus the RSS at its end, MB."""
        return max(r for i, r in self.samples if i >= self.warmup) - self.base

    @property
    def kb_per_iteration(self) -> float:
        """Least-squares slope of RSS over the iterations after the warm-up, KB."""
        pts = np.array([(i, r) for i, r in self.samples if i >= self.warmup], dtype=float)
        if len(pts) < 2:
            return 0.0
        return float(np.polyfit(pts[:, 0], pts[:, 1], 1)[0] * 1024)

    def row(self, name: str, bound_mb: float) -> str:
        verdict = "met" if self.growth <= bound_mb else "missed"
        return (
            f"| {name} | {self.total:,} | {self.samples[0][1]:.0f} | {self.base:.0f} | "
            f"{self.end:.0f} | {self.growth:+.1f} | {self.kb_per_iteration:+.2f} | "
            f"{self.seconds / self.total * 1e3:.0f} | flat within {bound_mb:.0f} MB: {verdict} |"
        )


TRACE_HEADER = (
    "| loop | iterations | RSS at start (MB) | after warm-up (MB) | at end (MB) | "
    "max growth after warm-up (MB) | slope (KB / iteration) | ms / iteration | target |\n"
    "|---|---|---|---|---|---|---|---|---|"
)


# -- env: resets and create/close cycles of the ParallelEnv ------------------------------------


ACTIONS = {"uav": [0.3, 0.2, -0.1, 0.1], "ugv": [0.6, 0.1, 0.0]}


def reset_loop(resets: int) -> dict:
    """One ``parallel_env()``, ``resets`` x (``reset(seed=i)`` + 1 step)."""
    import agc_env

    env = agc_env.parallel_env()
    actions = {k: np.array(v) for k, v in ACTIONS.items()}

    def one_reset(i: int) -> None:
        # Every 100th reset runs another episode (the Simulation is rebuilt).
        options = {"episode": (i // 100) % 50} if i % 100 == 0 else None
        env.reset(seed=i, options=options)
        env.step(actions)

    trace = RssTrace.run(resets, warmup=min(resets // 10, 1000), body=one_reset, every=250)
    env.close()
    return {"trace": dataclasses.asdict(trace)}


def cycle_loop(cycles: int) -> dict:
    """``cycles`` x (a new env, reset, 2 steps, close), and how many closed envs live on."""
    import agc_env

    actions = {k: np.array(v) for k, v in ACTIONS.items()}
    refs: list[weakref.ref] = []

    def one_cycle(i: int) -> None:
        e = agc_env.parallel_env("town10hd", i % 50)  # positional: runs on 0.1 too
        e.reset(seed=i)
        e.step(actions)
        e.step(actions)
        e.close()
        refs.append(weakref.ref(e))

    # The warm-up covers all 50 episodes once (their obstacle maps and draw lists).
    trace = RssTrace.run(cycles, warmup=min(50, cycles // 2), body=one_cycle, every=50)
    alive_before_gc = sum(r() is not None for r in refs)
    gc.collect()
    alive = sum(r() is not None for r in refs)
    return {"trace": dataclasses.asdict(trace), "alive_before_gc": alive_before_gc, "alive": alive}


LOOPS = {"resets": reset_loop, "cycles": cycle_loop}


def env_section(args: argparse.Namespace) -> str:
    """10,000 resets of one env and 2,000 create/reset/step/close cycles, default config
    (full-size cameras, as the benchmark runs them), cycling through the suite's 50
    episodes; RSS must stay flat and every closed env must be garbage-collected. Each loop
    runs in a process of its own (what one loop leaves does not count against the other),
    both at once unless ``--serial``."""
    resets, cycles = args.resets, args.cycles
    load_before = load()
    t0 = time.perf_counter()
    script = str(Path(__file__).resolve())
    runs = {}
    for name, n in (("resets", resets), ("cycles", cycles)):
        cmd = [sys.executable, script, "env", "--loop", name, f"--{name}", str(n)]
        runs[name] = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        if args.serial:
            runs[name].wait()
    out = {}
    for name, proc in runs.items():
        stdout, _ = proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"the {name} loop failed (exit {proc.returncode})")
        out[name] = json.loads(stdout.strip().splitlines()[-1])
    reset_trace = RssTrace(**out["resets"]["trace"])
    cycle_trace = RssTrace(**out["cycles"]["trace"])
    alive_before_gc, alive = out["cycles"]["alive_before_gc"], out["cycles"]["alive"]
    minutes = (time.perf_counter() - t0) / 60

    bound = args.bound_mb
    together = "one after the other" if args.serial else "side by side"
    lines = [
        "## Env lifecycles (`python benchmarks/soak.py env`)",
        "",
        f"Machine: {machine()}; load average {load_before} before, {load()} after;"
        f" the two loops in processes of their own, {together}, {minutes:.0f} min in all.",
        "",
        f"- resets: one `parallel_env()` (default config: 1280x960 and 960x540 cameras), "
        f"{resets:,} x (`reset(seed=i)` + 1 step); every 100th reset switches to another "
        "of the 50 Town10HD episodes (`options={'episode': k}`, a new Simulation).",
        f'- cycles: {cycles:,} x (`parallel_env("town10hd", i % 50)`, `reset`, 2 steps, '
        "`close`), no explicit `gc.collect()` in the loop.",
        "",
        TRACE_HEADER,
        reset_trace.row("reset + step", bound),
        cycle_trace.row("create / reset / close", bound),
        "",
        f"Closed envs still alive at the end: {alive_before_gc} of {cycles:,} before one "
        f"`gc.collect()`, {alive} after (target: 0 after: "
        f"{'met' if alive == 0 else 'missed'}).",
    ]
    return "\n".join(lines)


SECTIONS: dict[str, Callable[[argparse.Namespace], str]] = {
    "interrupts": interrupts_section,
    "env": env_section,
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("section", choices=sorted(SECTIONS))
    ap.add_argument("--trials", type=int, default=10, help="interrupts: trials (default 10)")
    ap.add_argument("--bound", type=float, default=30.0, help="interrupts: hang after (s)")
    ap.add_argument("--resets", type=int, default=10_000, help="env: resets of one env")
    ap.add_argument("--cycles", type=int, default=2_000, help="env: create/close cycles")
    ap.add_argument("--bound-mb", type=float, default=50.0, help="env: allowed RSS growth (MB)")
    ap.add_argument("--serial", action="store_true", help="env: one loop after the other")
    ap.add_argument("--loop", choices=sorted(LOOPS), help=argparse.SUPPRESS)  # a child's part
    ap.add_argument("--no-write", action="store_true", help="print, do not write the doc")
    args = ap.parse_args(argv)
    if args.loop:
        print(json.dumps(LOOPS[args.loop](getattr(args, args.loop))))
        return 0
    body = SECTIONS[args.section](args)
    print(body)
    if not args.no_write:
        if not DOC.is_file():
            DOC.write_text(HEADER, "utf-8")
        write_section(args.section, body, doc=DOC)
        print(f"wrote the {args.section} section of {DOC}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
