"""Benchmark throughput: `agc-vln bench` as a user runs it, timed end to end.

    python benchmarks/bench_speed.py            # all three cases, writes docs/performance.md
    python benchmarks/bench_speed.py --quick    # 10 episodes x 1 run per case, print only
    python benchmarks/bench_speed.py --cases agc-vln,http --no-write
    python benchmarks/bench_speed.py --cases all --episodes 0-9   # a labelled subset

Cases (targets from the benchmark issue, on the 2-core reference machine):
- ``agc-vln``: ``agc-vln bench --methods agc-vln`` (100 episodes), under 90 s;
- ``all``: the default ``agc-vln bench`` (5 methods x 50 episodes x 2 runs), under 5 minutes;
- ``http``: ``--methods agc-vln`` through ``agc-vln serve`` and litellm
  (``--vlm openai/agc-offline --api-base http://127.0.0.1:PORT/v1``), under 3 minutes.

Each case runs the real command in a subprocess into a fresh ``--out`` and reads its
records: episodes per second and the simulated-to-wall time ratio (summed episode sim
time over wall time) are computed from them. ``--episodes`` runs a subset of the suite
(its runs per episode as the case's own): the table then says so and gives the whole
case's wall time extrapolated by episodes, labelled as such; CPU s / episode is the
subset's own.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perf_doc import machine, write_section  # noqa: E402

CASES = {
    "agc-vln": (["--methods", "agc-vln"], 90.0),
    "all": ([], 300.0),
    "http": (["--methods", "agc-vln"], 180.0),
}


def start_server() -> tuple[subprocess.Popen, str]:
    """``agc-vln serve`` on a free loopback port; returns the process and its base URL."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "agc_agents.cli", "serve", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    line = proc.stdout.readline()
    start = line.find("http://")
    if start < 0:
        proc.kill()
        raise RuntimeError(f"agc-vln serve did not report its URL: {line!r}")
    return proc, line[start:].split()[0]


def run_case(
    name: str, quick: bool, workers: int | None, keep: bool = False, episodes: str | None = None
) -> dict:
    args, target = CASES[name]
    out = Path(tempfile.mkdtemp(prefix=f"bench-{name}-"))
    user = list(args)
    if quick:
        user += ["--episodes", "0-9", "--runs", "1"]
    elif episodes:
        user += ["--episodes", episodes]
    if workers:
        user += ["--workers", str(workers)]
    shown = list(user)
    server = None
    if name == "http":
        server, url = start_server()
        user += ["--vlm", "openai/agc-offline", "--api-base", url]
        shown += ["--vlm", "openai/agc-offline", "--api-base", "http://127.0.0.1:PORT/v1"]
    cmd = [sys.executable, "-m", "agc_agents.cli", "bench", *user]
    cmd += ["--out", str(out), "--no-progress", "--no-figures"]
    load0 = os.getloadavg()[0]
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    try:
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        load1 = os.getloadavg()[0]
    finally:
        if server is not None:
            server.terminate()
            server.wait(timeout=10)
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the server's CPU counts once reaped
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    ok = [r for r in records if r["status"] == "ok"]
    sim = sum(r["sim_time"] for r in ok)
    summary = json.loads((out / "summary.json").read_text())
    if not keep:
        shutil.rmtree(out, ignore_errors=True)
    return {
        "case": name,
        "command": " ".join(["agc-vln bench", *shown]),
        "episodes": len(records),
        "errors": len(records) - len(ok),
        "wall_s": wall,
        "episodes_per_s": len(records) / wall,
        "sim_to_wall": sim / wall,
        "sr_joint": {m: row["SR_joint"] for m, row in summary.items()},
        "target_s": None if quick else target,
        "subset": episodes if episodes and not quick else None,
        "suite_size": summary_size(out, records) if episodes and not quick else None,
        # CPU of the bench process and its workers (the server's too for "http"): a
        # measure that other load on a shared machine does not inflate
        "cpu_s": (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime),
        "load": (load0, load1),
        "out": str(out) if keep else None,
    }


def summary_size(out: Path, records: list[dict]) -> int:
    """Episodes of the whole case: the suite's size x methods x runs of the records."""
    from agc_agents.bench.batch import suite_size

    methods = {r["method"] for r in records}
    runs = {r["run"] for r in records}
    return suite_size(records[0]["suite"]) * len(methods) * len(runs)


PROFILED = (
    ("camera renders", "agc_env/simulation.py", "render_camera"),
    ("offline VLM queries", "agc_agents/vlm/offline.py", "query"),
    ("physics (car + drone)", "agc_env/physics/world.py", "step"),
    ("policies' act", "agc_agents/policy.py", "act"),
)


def profile_episode(team: str = "agc-vln", episode: int = 0) -> str:
    """Where one episode's time goes (cProfile, cumulative seconds), as markdown."""
    import cProfile
    import pstats

    from agc_agents.bench.runner import EpisodeSpec, derive_seed, run_episode

    spec = EpisodeSpec(
        method=team,
        team=team,
        suite="town10hd",
        episode=episode,
        run=0,
        seed=derive_seed(0, episode, 0),
    )
    run_episode(spec)  # warm: town, raster and suite caches, imports
    prof = cProfile.Profile(time.process_time)  # CPU time: other load does not count
    t0 = time.process_time()
    prof.enable()
    record = run_episode(spec)
    prof.disable()
    total = time.process_time() - t0
    stats = pstats.Stats(prof).stats
    rows = [
        f"One `{team}` episode (town10hd #{episode}, {record.sim_time:.0f} s simulated, "
        f"{record.steps} steps) in process, caches warm: {total:.2f} CPU s "
        f"({1000 * total / max(1, record.steps):.2f} ms per step). Cumulative time by part "
        "(cProfile; parts can nest):",
        "",
        "| part | calls | cumulative s | share |",
        "|---|---|---|---|",
    ]
    for label, file, func in PROFILED:
        calls = cum = 0.0
        for (path, _, name), (_, ncalls, _, ct, _) in stats.items():
            if name == func and path.replace("\\", "/").endswith(file):
                calls += ncalls
                cum += ct
        rows.append(f"| {label} | {int(calls)} | {cum:.2f} | {100 * cum / total:.0f}% |")
    return "\n".join(rows)


def previous_rows(doc: Path, keep: set[str]) -> dict[str, str]:
    """Table rows of earlier runs (by case) in the doc's bench section, to keep."""
    if not doc.is_file():
        return {}
    text = doc.read_text("utf-8")
    start, end = text.find("<!-- bench:start -->"), text.find("<!-- bench:end -->")
    rows = {}
    for line in text[start:end].splitlines() if start >= 0 else []:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| ") and cells and cells[0] in keep:
            rows[cells[0]] = line
    return rows


def render(results: list[dict], quick: bool, kept: dict[str, str] | None = None) -> str:
    lines = [
        "## Benchmark throughput (`agc-vln bench`)",
        "",
        f"`python benchmarks/bench_speed.py{' --quick' if quick else ''}` on {machine()}; "
        "offline VLM, default workers (all cores). Episodes/s and the simulated-to-wall "
        "ratio (episode sim time summed over all episodes, divided by wall time) come from "
        "the run's own records. CPU s / episode counts the bench process, its workers (and "
        "the server for `http`); the load average (1 min, before-after) shows how busy the "
        "shared machine was: with a load above the 2 cores, wall times are inflated.",
        "",
        "| case | command | episodes | errors | wall (s) | episodes/s | sim s / wall s "
        "| CPU s / episode | load avg | target | SR_joint |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    fresh = {r["case"]: r for r in results}
    for case in [c for c in CASES if c in fresh or c in (kept or {})]:
        if case not in fresh:
            lines.append(kept[case])
            continue
        r = fresh[case]
        if r["target_s"] is None:
            target = "—"
        elif r.get("subset"):
            whole = r["wall_s"] * r["suite_size"] / max(1, r["episodes"])
            met = "met" if whole < r["target_s"] else "missed"
            target = (
                f"< {r['target_s']:.0f} s: {met} (extrapolated from the subset: "
                f"{whole:.0f} s for {r['suite_size']} episodes)"
            )
        else:
            met = "met" if r["wall_s"] < r["target_s"] else "missed"
            target = f"< {r['target_s']:.0f} s: {met}"
        sr = ", ".join(f"{m} {100 * v:.0f}%" for m, v in r["sr_joint"].items() if v is not None)
        cpu = r["cpu_s"] / max(1, r["episodes"])
        lines.append(
            f"| {r['case']} | `{r['command']}` | {r['episodes']} | {r['errors']} | "
            f"{r['wall_s']:.1f} | {r['episodes_per_s']:.2f} | {r['sim_to_wall']:.0f} | "
            f"{cpu:.2f} | {r['load'][0]:.1f}-{r['load'][1]:.1f} | {target} | {sr} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated: agc-vln,all,http")
    ap.add_argument(
        "--quick", action="store_true", help="10 episodes x 1 run per case (implies --no-write)"
    )
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--episodes", default=None, help="a subset of the suite, e.g. 0-9 (labelled)")
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--keep", action="store_true", help="keep each case's run directory")
    ap.add_argument(
        "--profile", action="store_true", help="add where one agc-vln episode spends its time"
    )
    args = ap.parse_args(argv)
    results = []
    for name in [c.strip() for c in args.cases.split(",") if c.strip() and c.strip() != "none"]:
        if name not in CASES:
            ap.error(f"unknown case {name!r}")
        r = run_case(name, args.quick, args.workers, args.keep, args.episodes)
        print(
            f"{name}: {r['episodes']} episodes in {r['wall_s']:.1f} s "
            f"({r['episodes_per_s']:.2f}/s, sim/wall {r['sim_to_wall']:.0f}), "
            f"errors {r['errors']}",
            flush=True,
        )
        results.append(r)
    from perf_doc import DOC

    kept = previous_rows(DOC, set(CASES) - {r["case"] for r in results})
    text = render(results, args.quick, kept)
    if args.profile:
        text += "\n\n" + profile_episode()
    print(text)
    if not (args.no_write or args.quick):
        write_section("bench", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
