"""What `agc-vln bench` costs per episode and how soon a worker begins, this checkout against
another, alternating so that both share the machine's load.

    python benchmarks/bench_costs.py                         # default methods, episodes 0-4
    python benchmarks/bench_costs.py --baseline /tmp/main    # + the same for another checkout
    python benchmarks/bench_costs.py --episodes 0-9 --rounds 2 --no-write

Each case runs :func:`agc_agents.bench.run_benchmark` (the default methods, offline VLM,
processes executor, 2 workers, one run per episode) in a fresh interpreter whose
``PYTHONPATH`` is the checkout. Every episode is wrapped (in its worker) to note its CPU
seconds (``time.process_time``) and, for a worker's first episode, how long after the
worker process started its env finished ``reset`` (the worker's start-up: imports, town,
suite, raster, env). *CPU s / episode* is the processor time of the bench process and all
its workers (``getrusage``), divided by the episodes: what the bench target counts.
Figures measured in the same invocation are the ones to compare; the 1-minute load
average is given with each.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from perf_doc import machine, write_section  # noqa: E402

LOG_ENV = "AGC_BENCH_COSTS_LOG"
_first_reset: list[float] = []


def _process_age() -> float:
    """Seconds since this process started (Linux ``/proc``; forked or spawned alike)."""
    with open("/proc/self/stat") as f:
        start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
    return time.clock_gettime(time.CLOCK_BOOTTIME) - start_ticks / os.sysconf("SC_CLK_TCK")


def _note_first_reset() -> None:
    """Patch the env's reset (once per process) to note the process's age after the first."""
    from agc_env.env import AirGroundEnv

    if getattr(AirGroundEnv.reset, "_costs_patched", False):
        return
    reset = AirGroundEnv.reset

    def timed(self, *args, **kwargs):
        out = reset(self, *args, **kwargs)
        if not _first_reset:
            _first_reset.extend((_process_age(), time.process_time()))
        return out

    timed._costs_patched = True  # type: ignore[attr-defined]
    AirGroundEnv.reset = timed


def costed_episode(spec, vlm=None):
    """:func:`run_episode`, appending its CPU time (and, for this worker's first
    episode, the worker's age when the env was reset) to ``$AGC_BENCH_COSTS_LOG``."""
    from agc_agents.bench.runner import run_episode

    first = not _first_reset
    if first:
        _note_first_reset()
    t0 = time.process_time()
    record = run_episode(spec, vlm=vlm)
    cpu = time.process_time() - t0
    line = {"pid": os.getpid(), "method": spec.method, "cpu_s": cpu}
    if first and _first_reset:
        line["begin_s"], line["begin_cpu_s"] = _first_reset
    with open(os.environ[LOG_ENV], "a") as f:
        f.write(json.dumps(line) + "\n")
    return record


CASE = """
import json, os, resource, sys, time
sys.path.insert(0, sys.argv[1])
import bench_costs
from agc_agents.bench import BenchConfig, run_benchmark
config = BenchConfig(out=sys.argv[2], runs=1, episodes=tuple(json.loads(sys.argv[3])),
                     workers=2, progress=False, figures=False)
load0 = os.getloadavg()[0]
t0 = time.perf_counter()
report = run_benchmark(config, episode_fn=bench_costs.costed_episode)
wall = time.perf_counter() - t0
cpu = sum(getattr(resource.getrusage(who), f) for who in
          (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN) for f in ("ru_utime", "ru_stime"))
print("RESULT " + json.dumps({"wall_s": wall, "cpu_s": cpu, "errors": len(report.errors),
                              "load": [load0, os.getloadavg()[0]]}))
"""


def run_case(tree: Path, episodes: list[int]) -> dict:
    """One bench batch with ``tree``'s packages; its totals and per-episode costs."""
    with tempfile.TemporaryDirectory(prefix="bench-costs-") as tmp:
        log = Path(tmp) / "costs.jsonl"
        env = dict(os.environ, PYTHONPATH=str(tree), **{LOG_ENV: str(log)})
        out = subprocess.run(
            [
                sys.executable,
                "-c",
                CASE,
                str(ROOT / "benchmarks"),
                f"{tmp}/run",
                json.dumps(episodes),
            ],
            cwd=str(tree),
            env=env,
            capture_output=True,
            text=True,
        )
        lines = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
        if out.returncode != 0 or not lines:
            raise RuntimeError(f"the bench case failed in {tree}:\n{out.stderr[-3000:]}")
        result = json.loads(lines[-1][len("RESULT ") :])
        costs = [json.loads(x) for x in log.read_text().splitlines()]
        records = {}
        for line in (Path(tmp) / "run" / "episodes.jsonl").read_text().splitlines():
            rec = json.loads(line)
            records[f"{rec['method']}|{rec['episode']}|{rec['run']}"] = rec
    n = len(costs)
    begins = [c["begin_s"] for c in costs if "begin_s" in c]
    begin_cpu = [c["begin_cpu_s"] for c in costs if "begin_s" in c]
    firsts = {id(c) for c in costs if "begin_s" in c}
    warm: dict[str, list[float]] = {}
    for c in costs:
        if id(c) not in firsts:
            warm.setdefault(c["method"], []).append(c["cpu_s"])
    first_cpu = [c["cpu_s"] for c in costs if id(c) in firsts]
    return {
        **result,
        "episodes": n,
        "cpu_per_episode": result["cpu_s"] / max(1, n),
        "begin_s": begins,
        "begin_cpu_s": begin_cpu,
        "first_cpu_s": first_cpu,
        "warm_cpu_s": {m: statistics.median(v) for m, v in sorted(warm.items())},
        "records": records,
    }


def differing(a: dict, b: dict) -> list[str]:
    """Keys of the episodes whose records differ between two cases (or are missing)."""
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def render(rows: list[tuple[str, dict]], episodes: str, what: str | None = None) -> str:
    methods = sorted({m for _, r in rows for m in r["warm_cpu_s"]})
    head = " | ".join(f"{m} (median)" for m in methods)
    title = "What an episode costs" + (f": {what}" if what else "")
    lines = [
        f"## {title} (`python benchmarks/bench_costs.py`)",
        "",
        f"Machine: {machine()}. The default methods on Town10HD episodes {episodes}, one "
        "run, offline VLM, 2 worker processes, through `run_benchmark`; checkouts "
        "alternate so that they share the machine's load. *Worker begins* is the time from "
        "a worker process's start to its first episode's env reset (imports, town, suite, "
        "raster and env included), in wall seconds and in the worker's own CPU seconds (the "
        "figure other load does not inflate); *CPU s / episode* counts the bench process "
        "and all its workers; the per-method columns are the CPU s of an episode in its worker, a "
        "worker's first episode left out.",
        "",
        f"| checkout | episodes | errors | wall (s) | CPU s / episode | worker begins (s) "
        f"| worker begins (CPU s) "
        f"| a worker's first episode, CPU s | {head} | load avg |",
        "|---|---|---|---|---|---|---|---|" + "---|" * len(methods) + "---|",
    ]
    for label, r in rows:
        begins = ", ".join(f"{b:.2f}" for b in r["begin_s"])
        begin_cpu = ", ".join(f"{b:.2f}" for b in r["begin_cpu_s"])
        first = ", ".join(f"{c:.2f}" for c in r["first_cpu_s"])
        cells = " | ".join(
            f"{r['warm_cpu_s'][m]:.2f}" if m in r["warm_cpu_s"] else "—" for m in methods
        )
        lines.append(
            f"| {label} | {r['episodes']} | {r['errors']} | {r['wall_s']:.1f} | "
            f"{r['cpu_per_episode']:.2f} | {begins} | {begin_cpu} | {first} | {cells} | "
            f"{r['load'][0]:.1f}-{r['load'][1]:.1f} |"
        )
    return "\n".join(lines)


def parse_range(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", default="0-4", help="Town10HD episodes, e.g. 0-4 or 0,3,7")
    ap.add_argument("--baseline", type=Path, default=None, help="another checkout to compare")
    ap.add_argument("--rounds", type=int, default=1, help="alternations of the checkouts")
    ap.add_argument("--section", default="bench-costs", help="the docs/performance.md section")
    ap.add_argument("--what", default=None, help="what the comparison is, for the heading")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    episodes = parse_range(args.episodes)
    trees = [("this branch", ROOT)]
    if args.baseline is not None:
        trees.insert(0, (f"baseline ({args.baseline.resolve().name})", args.baseline.resolve()))
    rows = []
    for k in range(args.rounds):
        for label, tree in trees:
            r = run_case(tree, episodes)
            name = label if args.rounds == 1 else f"{label}, round {k + 1}"
            shown = {key: v for key, v in r.items() if key != "records"}
            print(f"{name}: {json.dumps(shown)}", flush=True)
            rows.append((name, r))
    text = render(rows, args.episodes, args.what)
    if args.baseline is not None:
        diff = differing(rows[0][1]["records"], rows[1][1]["records"])
        text += (
            f"\n\nEpisode records of the two checkouts: {len(rows[1][1]['records'])} compared, "
            f"{len(diff)} differ{': ' + ', '.join(diff[:10]) if diff else ' (identical)'}."
        )
    print(text)
    if not args.no_write:
        write_section(args.section, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
