"""Long-running reliability checks: memory stays flat, nothing leaks, nothing hangs.

    python benchmarks/soak.py                  # every section, written to docs/reliability.md
    python benchmarks/soak.py --section env    # one section
    python benchmarks/soak.py --quick          # a tenth of the work, printed only

Each section is a function that runs its checks and returns a Markdown body with a
verdict per target; it owns the block ``<!-- soak-NAME:start/end -->`` of
``docs/reliability.md``, so sections are rerun (and added) independently. To add one,
write ``def NAME_section(args) -> str`` (plus options in ``NAME_options``) and list it
in :data:`SECTIONS`.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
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

Long-running checks by `benchmarks/soak.py` (fast versions of the same checks run in the
test suite). Each section says the command that produced it; rerun it to refresh. The
machine is shared: wall times vary with its load (given with each section), memory does
not.
"""


def load() -> str:
    """The 1-, 5- and 15-minute load averages."""
    return ", ".join(f"{x:.1f}" for x in os.getloadavg())


# -- memory traces ---------------------------------------------------------------------------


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


# -- section: env ------------------------------------------------------------------------------


def env_options(ap: argparse.ArgumentParser) -> None:
    g = ap.add_argument_group("env section")
    g.add_argument("--resets", type=int, default=10_000, help="resets of one env")
    g.add_argument("--cycles", type=int, default=2_000, help="create/reset/close cycles")
    g.add_argument("--bound-mb", type=float, default=50.0, help="allowed RSS growth")


def env_section(args: argparse.Namespace) -> str:
    """10,000 resets of one env and 2,000 create/reset/step/close cycles, default config
    (full-size cameras, as the benchmark runs them), cycling through the suite's 50
    episodes; RSS must stay flat and every closed env must be garbage-collected."""
    import agc_env

    scale = 10 if args.quick else 1
    resets, cycles = max(args.resets // scale, 100), max(args.cycles // scale, 60)
    actions = {"uav": np.array([0.3, 0.2, -0.1, 0.1]), "ugv": np.array([0.6, 0.1, 0.0])}
    load_before = load()

    reset_trace = _reset_loop(agc_env.parallel_env(), resets, actions)
    refs: list[weakref.ref] = []

    def one_cycle(i: int) -> None:
        e = agc_env.parallel_env("town10hd", i % 50)  # positional: runs on 0.1 too
        e.reset(seed=i)
        e.step(actions)
        e.step(actions)
        e.close()
        refs.append(weakref.ref(e))

    # The warm-up covers all 50 episodes once (their obstacle maps and draw lists).
    cycle_trace = RssTrace.run(cycles, warmup=min(50, cycles // 2), body=one_cycle, every=50)
    alive_before_gc = sum(r() is not None for r in refs)
    gc.collect()
    alive = sum(r() is not None for r in refs)

    bound = args.bound_mb
    lines = [
        "## Env lifecycles (`python benchmarks/soak.py --section env`)",
        "",
        f"Machine: {machine()}; load average {load_before} before, {load()} after.",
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


def _reset_loop(env, resets: int, actions: dict) -> RssTrace:
    def one_reset(i: int) -> None:
        # Every 100th reset runs another episode (the Simulation is rebuilt).
        options = {"episode": (i // 100) % 50} if i % 100 == 0 else None
        env.reset(seed=i, options=options)
        env.step(actions)

    trace = RssTrace.run(resets, warmup=min(resets // 10, 1000), body=one_reset, every=250)
    env.close()
    return trace


SECTIONS: dict[str, tuple[Callable[[argparse.ArgumentParser], None], Callable[..., str]]] = {
    "env": (env_options, env_section),
}
"""Section name -> (add its command-line options, run it and return its Markdown)."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--section", action="append", choices=sorted(SECTIONS), help="repeatable")
    ap.add_argument("--quick", action="store_true", help="a tenth of the work; print only")
    ap.add_argument("--no-write", action="store_true", help="print only")
    for add_options, _ in SECTIONS.values():
        add_options(ap)
    args = ap.parse_args(argv)
    for name in args.section or list(SECTIONS):
        body = SECTIONS[name][1](args)
        print(body, flush=True)
        if not (args.quick or args.no_write):
            write_section(f"soak-{name}", body, doc=DOC, header=HEADER)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
