"""The latency distribution of a VLM backend, fitted as ``latency.mode=sampled`` wants it.

    python benchmarks/vlm_latency.py              # writes the "latency" section of docs/vlm.md
    python benchmarks/vlm_latency.py --no-write   # print only
    python benchmarks/vlm_latency.py --n 60       # requests per task (default 40)

It starts ``agc-vln serve`` (a subprocess, as a user runs it) and sends the agents'
requests (simulator renders of Town10HD, the same as ``vlm_throughput.py``) one at a
time through ``LiteLLMClient("openai/agc-offline")``, timing each call end to end (JPEG
encoding, HTTP, the responder, parsing). The fit is the lognormal ``sampled`` draws from:
median = ``exp(mean(log t))``, sigma = ``std(log t)``. This is the offline backend's
latency, not a hosted model's; for those, measure the same way against the real model
(``--model``, ``--api-base``) or set the two parameters.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench_speed import start_server  # noqa: E402
from perf_doc import machine, write_section  # noqa: E402
from vlm_throughput import make_requests  # noqa: E402

from agc_agents.vlm import LiteLLMClient  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "vlm.md"


def lognormal_fit(latencies: list[float]) -> tuple[float, float]:
    """``(median, sigma)`` of a lognormal fitted to ``latencies`` (seconds)."""
    logs = np.log(np.asarray(latencies, float))
    return float(np.exp(logs.mean())), float(logs.std(ddof=1))


def measure(client: LiteLLMClient, reqs, n: int) -> dict[str, list[float]]:
    """Wall-clock seconds of ``n`` sequential calls per task."""
    out: dict[str, list[float]] = {}
    for task, items in reqs.items():
        client.query(task, items[0][0], [items[0][1]])  # warm up
        lat = []
        for k in range(n):
            prompt, img = items[k % len(items)]
            reply = client.query(task, prompt, [img], seed=k)
            if reply.error is not None and reply.error.kind not in ("no_json", "wrong_count"):
                raise RuntimeError(f"{task}: {reply.error.kind}: {reply.error}")
            lat.append(reply.latency_s)
        out[task] = lat
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=40, help="requests per task")
    ap.add_argument("--model", default=None, help="a litellm model (default: agc-vln serve)")
    ap.add_argument("--api-base", default=None, help="its server URL, if self-hosted")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    reqs = make_requests()
    proc, url = start_server() if args.model is None else (None, args.api_base)
    model = args.model or "openai/agc-offline"
    try:
        client = LiteLLMClient(model, api_base=url, retries=0, timeout=60)
        t0 = time.perf_counter()
        lat = measure(client, reqs, args.n)
        wall = time.perf_counter() - t0
    finally:
        if proc is not None:
            proc.terminate()
            proc.wait(timeout=10)
    if args.model is not None:  # someone else's model: print, never overwrite the doc
        args.no_write = True
    every = [t for ts in lat.values() for t in ts]
    lines = [
        "## Latency of the offline backend (`latency.mode=sampled`)",
        "",
        f"`python benchmarks/vlm_latency.py --n {args.n}`: `agc-vln serve` (subprocess) "
        'queried one request at a time through `LiteLLMClient("openai/agc-offline")`, '
        "the agents' requests on 1280 x 960 Town10HD renders, each call timed end to end. "
        f"Machine: {machine()}; 1-minute load average {load:.1f} at the start (other jobs "
        "on the cores lengthen the calls and widen the spread).",
        "",
        "| task | calls | median (s) | sigma (log) | p10 (s) | p90 (s) |",
        "|---|---|---|---|---|---|",
    ]
    for task, ts in [*lat.items(), ("all", every)]:
        med, sig = lognormal_fit(ts)
        p10, p90 = np.percentile(ts, [10, 90])
        lines.append(f"| {task} | {len(ts)} | {med:.3f} | {sig:.2f} | {p10:.3f} | {p90:.3f} |")
    med, sig = lognormal_fit(every)
    lines += [
        "",
        "To simulate this backend's own latency: "
        f"`--set team.latency.seconds={med:.3f} --set team.latency.sigma={sig:.2f}` "
        "(`latency.mode=sampled` is the default). The default median of 3 s and sigma of "
        "0.4 are parameters standing for a hosted model, not measurements of one: no "
        "hosted model could be reached from this machine. Measure one with "
        "`--model` and `--api-base` (or the provider's key in the environment).",
        "",
        f"(wall time {wall:.0f} s; a lognormal fits when the log-latencies are roughly "
        f"symmetric: their skew here is {_skew(np.log(every)):+.2f})",
    ]
    body = "\n".join(lines)
    print(body)
    if not args.no_write:
        write_section("latency", body, DOC)
    return 0


def _skew(x: np.ndarray) -> float:
    x = np.asarray(x, float)
    s = x.std()
    return float(((x - x.mean()) ** 3).mean() / s**3) if s > 0 and math.isfinite(s) else 0.0


if __name__ == "__main__":
    raise SystemExit(main())
