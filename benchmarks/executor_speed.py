"""Episodes/s of the benchmark's executors on one machine, and what one episode costs a
worker: ``--workers 1`` and ``2`` local processes, a local Ray, and a Ray "cluster" of one
node started with ``ray start --head`` and reached with ``--ray-address``.

    python benchmarks/executor_speed.py              # writes the "executors" section
    python benchmarks/executor_speed.py --episodes 0-3 --no-write

Every case runs the same batch (AGC-VLN, offline VLM, one run per episode) through
:func:`agc_agents.bench.run_benchmark`. Each episode is wrapped to note, in its worker,
the CPU seconds it took (``time.process_time``) and the worker's peak resident memory
after it: what a cluster operator sizes a node by. Ratios between cases measured in the
same invocation are the figures to read; the load average says how busy the machine was.
"""

from __future__ import annotations

import argparse
import contextlib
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

COST_LOG_ENV = "AGC_BENCH_COST_LOG"


def measured_episode(spec, vlm=None):
    """:func:`run_episode`, appending its CPU time and the worker's peak RSS to the file
    named by ``$AGC_BENCH_COST_LOG`` (one JSON line per episode)."""
    from agc_agents.bench.runner import run_episode

    t0 = time.process_time()
    record = run_episode(spec, vlm=vlm)
    cpu = time.process_time() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    with open(os.environ[COST_LOG_ENV], "a") as f:
        f.write(json.dumps({"pid": os.getpid(), "cpu_s": cpu, "peak_mb": peak_mb}) + "\n")
    return record


def run_case(name: str, episodes: tuple[int, ...], executor: str, workers: int, address=None):
    from agc_agents.bench import BenchConfig, run_benchmark

    out = Path(tempfile.mkdtemp(prefix="exec-case-"))
    log = Path(os.environ[COST_LOG_ENV])  # set before any worker (or Ray node) started
    seen = len(log.read_text().splitlines()) if log.exists() else 0
    config = BenchConfig(
        out=str(out / "run"),
        methods=("agc-vln",),
        runs=1,
        episodes=episodes,
        executor=executor,
        workers=workers,
        ray_address=address,
        progress=False,
        figures=False,
    )
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    report = run_benchmark(config, episode_fn=measured_episode)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    costs = [json.loads(x) for x in log.read_text().splitlines()[seen:]]
    errors = len(report.errors)
    shutil.rmtree(out, ignore_errors=True)
    first: dict[int, dict] = {}
    for c in costs:  # a worker's first episode also loads the town and builds its raster
        first.setdefault(c["pid"], c)
    warm = [c["cpu_s"] for c in costs if first[c["pid"]] is not c] or [0.0]
    cpu = sorted(c["cpu_s"] for c in costs)
    return {
        "cpu_warm_s": sum(warm) / len(warm),
        "cpu_first_s": sum(c["cpu_s"] for c in first.values()) / len(first),
        "case": name,
        "episodes": len(episodes),
        "errors": errors,
        "wall_s": wall,
        "episodes_per_s": len(episodes) / wall,
        "cpu_mean_s": sum(cpu) / len(cpu),
        "cpu_max_s": cpu[-1],
        "peak_mb": max(c["peak_mb"] for c in costs),
        "workers_seen": len({c["pid"] for c in costs}),
        "load": (load0, load1),
    }


def ray_head(port: int) -> subprocess.Popen:
    """``ray start --head --block`` on this machine (2 CPUs) in a session of its own, so
    that exactly its processes can be ended afterwards (see :func:`stop_head`)."""
    import socket

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    cmd = ["ray", "start", "--head", "--block", f"--port={port}", "--num-cpus=2"]
    cmd += ["--include-dashboard=false", "--disable-usage-stats"]
    proc = subprocess.Popen(
        cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                time.sleep(3.0)  # the GCS listens before the raylet has registered
                return proc
        if proc.poll() is not None:
            raise RuntimeError("ray start --head failed")
        time.sleep(0.5)
    raise RuntimeError("ray start --head did not listen in 300 s")


def stop_head(proc: subprocess.Popen) -> None:
    """End the head node started by :func:`ray_head`: its whole session, by pid."""
    import signal

    from agc_agents.bench.workers import processes_in_session

    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in processes_in_session(proc.pid):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        time.sleep(3.0)
    proc.wait(timeout=30)


def render(results: list[dict], episodes: str) -> str:
    base = next((r for r in results if r["case"] == "processes, 1 worker"), results[0])
    lines = [
        "## Executors and cluster sizing (`python benchmarks/executor_speed.py`)",
        "",
        f"Machine: {machine()}. The same batch in every case: `agc-vln bench --methods "
        f"agc-vln --episodes {episodes} --runs 1` (offline VLM), run through "
        "`run_benchmark` with each episode wrapped to note its CPU time and its worker's "
        "peak resident memory. *vs 1 worker* is the episodes/s ratio to the first row, "
        "measured in the same invocation; the 1-minute load average (before-after) shows "
        "how busy the shared machine was (above 2, every wall time is inflated).",
        "",
        "| executor | episodes | errors | wall (s) | episodes/s | vs 1 worker | CPU s / episode "
        "(all, max) | CPU s, a worker's first episode | CPU s, later episodes "
        "| worker peak RSS (MB) | load avg |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['case']} | {r['episodes']} | {r['errors']} | {r['wall_s']:.1f} | "
            f"{r['episodes_per_s']:.2f} | {r['episodes_per_s'] / base['episodes_per_s']:.2f}x | "
            f"{r['cpu_mean_s']:.2f}, {r['cpu_max_s']:.2f} | {r['cpu_first_s']:.2f} | "
            f"{r['cpu_warm_s']:.2f} | {r['peak_mb']:.0f} | "
            f"{r['load'][0]:.1f}-{r['load'][1]:.1f} |"
        )
    load = max(max(r["load"]) for r in results)
    cores = os.cpu_count() or 1
    if load > cores:
        lines += [
            "",
            f"The machine was busy with other jobs during this run (load average up to "
            f"{load:.0f} on {cores} cores): the workers did not get the cores to themselves, "
            "so the episodes/s ratios understate what more workers gain on idle cores. The "
            "CPU seconds per episode (each worker's own processor time) are the figures to "
            "size by; rerun on an idle machine for the scaling.",
        ]
    cpu = max(r["cpu_warm_s"] for r in results)
    peak = max(r["peak_mb"] for r in results)
    lines += [
        "",
        "### Running on a Ray cluster",
        "",
        "Install the same agc-vln (and its extras) on every node, then:",
        "",
        "```",
        "ray start --head --port=6379 --num-cpus=N          # on the head node",
        "ray start --address=HEAD_IP:6379 --num-cpus=N      # on each worker node",
        "agc-vln bench --executor ray --ray-address HEAD_IP:6379 --workers W --out DIR",
        "```",
        "",
        "The driver (the `agc-vln bench` process) writes `DIR` alone; each episode is one "
        "Ray task of 1 CPU, at most `2 x --workers` in flight. The last row above is this "
        "recipe on one machine (`ray start --head` here, then `--ray-address "
        "127.0.0.1:PORT`). To size it: once a worker has loaded the town (its first "
        f"episode costs more), one episode of AGC-VLN took {cpu:.1f} CPU s here and a "
        f"worker process peaked at {peak:.0f} MB "
        "resident, so a node with C cores runs C episodes at once and needs about "
        f"C x {peak:.0f} MB, plus what Ray's own processes take on the node (not measured "
        "here). Episodes "
        "share nothing but the records, which the driver writes. A `--cache` file is "
        "written where each episode runs: on a "
        "cluster, give every node its own path, or record with `--executor local` first and "
        "replay (`--replay`) from a copy on each node.",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", default="0-11", help="episode indices (default 0-11)")
    ap.add_argument("--no-ray", action="store_true", help="local processes only")
    ap.add_argument("--no-write", action="store_true", help="print, do not write the doc")
    args = ap.parse_args(argv)
    from agc_agents.cli import parse_episodes

    episodes = parse_episodes(args.episodes)
    tmp = tempfile.mkdtemp(prefix="exec-speed-")
    os.environ[COST_LOG_ENV] = os.path.join(tmp, "costs.jsonl")  # workers inherit it
    results = [
        run_case("processes, 1 worker", episodes, "processes", 1),
        run_case("processes, 2 workers", episodes, "processes", 2),
    ]
    if not args.no_ray:
        results.append(run_case("ray (local, started by the bench), 2", episodes, "ray", 2))
        port = 26379
        head = ray_head(port)
        try:
            results.append(
                run_case(
                    "ray cluster via --ray-address (ray start --head), 2",
                    episodes,
                    "ray",
                    2,
                    f"127.0.0.1:{port}",
                )
            )
        finally:
            stop_head(head)
    shutil.rmtree(tmp, ignore_errors=True)
    for r in results:
        print(r, file=sys.stderr)
    body = render(results, args.episodes)
    print(body)
    if not args.no_write:
        write_section("executors", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
