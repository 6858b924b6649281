"""Load test of ``agc-vln serve``: many concurrent clients, resets counted, latency percentiles.

    python benchmarks/serve_load.py                     # writes its section of docs/reliability.md
    python benchmarks/serve_load.py --no-write          # print only
    python benchmarks/serve_load.py --baseline ../main  # also another checkout's server

The real server runs as its own process (``python -m agc_agents.cli serve --port 0``).
``--clients`` client threads (50) start together behind a barrier; each sends
``--requests`` chat completions (a 1280 x 960 simulator render, the ``locate`` prompt,
encoded once up front so the clients cost little) in one of two patterns:

- ``keep-alive``: one HTTP/1.1 connection per client for all its requests (what litellm's
  pooled HTTP client does);
- ``new connection``: a new TCP connection per request, all clients at once (a connect
  storm: what the listen backlog must absorb).

A reset is any request that got no HTTP response (connection refused, reset or closed
early); an error is any other response than 200. Latency is per request, from sending to
the full body. ``--baseline DIR`` runs the same load against the server of another
checkout (e.g. ``main``) in the same run, for a before / after pair.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))
from perf_doc import machine, write_section  # noqa: E402

DOC = ROOT / "docs" / "reliability.md"
DOC_HEADER = """# Reliability

Measured by the scripts in `benchmarks/`; each section names the command that produced it.
"""


def request_body() -> bytes:
    """One locate request on a simulator render (Town10HD, 60 m, 1280 x 960)."""
    from vlm_throughput import make_requests

    from agc_agents.vlm import encode_image

    prompt, image = make_requests(1)["locate"][0]
    url = encode_image(image, 85)
    parts = [{"type": "text", "text": prompt}, {"type": "image_url", "image_url": {"url": url}}]
    body = {"model": "agc-offline", "messages": [{"role": "user", "content": parts}]}
    return json.dumps(body).encode()


def start_server(pythonpath: Path) -> tuple[subprocess.Popen, int]:
    env = dict(os.environ, PYTHONPATH=str(pythonpath))
    proc = subprocess.Popen(
        [sys.executable, "-m", "agc_agents.cli", "serve", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
        cwd=str(pythonpath),
    )
    line = proc.stdout.readline()
    start = line.find("http://")
    if start < 0:
        proc.kill()
        raise RuntimeError(f"agc-vln serve did not report its URL: {line!r}")
    port = int(line[start:].split()[0].rsplit(":", 1)[1].split("/")[0])
    return proc, port


def peak_rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def run_load(port: int, body: bytes, clients: int, requests: int, keep_alive: bool) -> dict:
    latencies: list[float] = []
    resets: list[str] = []
    errors: list[int] = []
    lock = threading.Lock()
    barrier = threading.Barrier(clients)
    headers = {"Content-Type": "application/json"}

    def client() -> None:
        conn = None
        barrier.wait()
        for _ in range(requests):
            try:
                if conn is None:
                    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=300)
                t0 = time.perf_counter()
                conn.request("POST", "/v1/chat/completions", body, headers)
                resp = conn.getresponse()
                resp.read()
                dt = time.perf_counter() - t0
                with lock:
                    latencies.append(dt)
                    if resp.status != 200:
                        errors.append(resp.status)
                if not keep_alive or resp.will_close:
                    conn.close()
                    conn = None
            except (OSError, http.client.HTTPException) as e:
                with lock:
                    resets.append(type(e).__name__)
                if conn is not None:
                    conn.close()
                conn = None
        if conn is not None:
            conn.close()

    threads = [threading.Thread(target=client) for _ in range(clients)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    lat = np.asarray(latencies) * 1000.0
    pct = {p: float(np.percentile(lat, p)) if lat.size else float("nan") for p in (50, 90, 99)}
    return {
        "requests": clients * requests,
        "answered": len(latencies),
        "resets": len(resets),
        "reset_kinds": sorted(set(resets)),
        "errors": len(errors),
        "wall_s": wall,
        "rps": len(latencies) / wall,
        "p50": pct[50],
        "p90": pct[90],
        "p99": pct[99],
        "max": float(lat.max()) if lat.size else float("nan"),
    }


def measure(label: str, path: Path, body: bytes, args: argparse.Namespace) -> list[dict]:
    proc, port = start_server(path)
    rows = []
    try:
        # warm: imports and the first request's allocations
        run_load(port, body, 2, 2, keep_alive=True)
        for keep_alive in (True, False):
            load = os.getloadavg()[0]
            r = run_load(port, body, args.clients, args.requests, keep_alive)
            r.update(
                server=label,
                pattern="keep-alive" if keep_alive else "new connection",
                load=load,
                rss=peak_rss_mb(proc.pid),
            )
            rows.append(r)
            print(
                f"{label} {r['pattern']}: {r['answered']}/{r['requests']} answered, "
                f"{r['resets']} resets {r['reset_kinds']}, {r['errors']} errors, "
                f"p50 {r['p50']:.0f} ms p99 {r['p99']:.0f} ms, {r['rps']:.1f} req/s",
                flush=True,
            )
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    return rows


def render(rows: list[dict], args: argparse.Namespace, body_kb: float) -> str:
    ours = [r for r in rows if r["server"] == "this branch"]
    total = sum(r["resets"] for r in ours)
    command = f" --baseline {args.baseline}" if args.baseline is not None else ""
    lines = [
        f"## `agc-vln serve` under load (`python benchmarks/serve_load.py{command}`)",
        "",
        f"Machine: {machine()}. The server runs as its own process with its defaults "
        f"(connection pool 64, listen backlog 256, {os.cpu_count()} workers); "
        f"{args.clients} client threads start together and send {args.requests} requests "
        f"each (a {body_kb:.0f} KB "
        "`locate` request on a 1280 x 960 render). *keep-alive*: one connection per "
        "client; *new connection*: one per request. A reset is a request without an HTTP "
        "response; latency is send to full body, in ms. The 1-minute load average at the "
        "start of each row shows how busy the shared machine was (latencies scale with it; "
        "the reset count does not).",
        "",
        f"**{args.clients} concurrent clients: {total} resets in "
        f"{sum(r['requests'] for r in ours)} requests.**",
        "",
        "| server | pattern | requests | answered | resets | errors | p50 | p90 | p99 | max "
        "| req/s | server peak RSS (MB) | load |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        kinds = f" ({', '.join(r['reset_kinds'])})" if r["reset_kinds"] else ""
        lines.append(
            f"| {r['server']} | {r['pattern']} | {r['requests']} | {r['answered']} | "
            f"{r['resets']}{kinds} | {r['errors']} | {r['p50']:.0f} | {r['p90']:.0f} | "
            f"{r['p99']:.0f} | {r['max']:.0f} | {r['rps']:.1f} | {r['rss']:.0f} | "
            f"{r['load']:.1f} |"
        )
    base = [r for r in rows if r["server"] != "this branch"]
    if base:
        lost = sum(r["resets"] for r in base)
        n = sum(r["requests"] for r in base)
        lines += [
            "",
            f"{base[0]['server']}: the server of `{args.baseline}` under the same load, in "
            f"the same run: {lost} of {n} requests reset ({100 * lost / n:.0f} %), peak RSS "
            f"{max(r['rss'] for r in base):.0f} MB against "
            f"{max(r['rss'] for r in ours):.0f} MB.",
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--requests", type=int, default=4, help="requests per client and pattern")
    ap.add_argument("--baseline", type=Path, default=None, help="another checkout's server too")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    if args.clients < 1 or args.requests < 1:
        ap.error("--clients and --requests must be >= 1")
    body = request_body()
    rows = measure("this branch", ROOT, body, args)
    if args.baseline is not None:
        base = args.baseline.resolve()
        rows += measure(f"baseline ({base.name})", base, body, args)
    text = render(rows, args, len(body) / 1024)
    print(text)
    if not args.no_write:
        if not DOC.is_file():
            DOC.write_text(DOC_HEADER, "utf-8")
        write_section("serve-load", text, DOC)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
