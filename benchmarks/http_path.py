"""Where a query through ``agc-vln serve`` + litellm spends its CPU, and the HTTP bench case.

    python benchmarks/http_path.py                 # per-call CPU; writes docs/performance.md
    python benchmarks/http_path.py --bench         # + bench_speed's http case (100 episodes)
    python benchmarks/http_path.py --bench --baseline DIR   # + the same for another checkout
    python benchmarks/http_path.py --no-write

Per call (a ``locate`` query on a 1280 x 960 simulator render, sequential, one client):
the client's parts in this process (JPEG + base64 encoding, the whole
``LiteLLMClient.query``, litellm's background logging thread included via process CPU)
and the server's parts measured on the same request body in process (JSON + base64 +
image decode, the offline responder). The client's CPU is spent in the bench process:
with the ``threads`` executor (remote models) that process also runs every episode's
simulation, so it is the one that bounds the HTTP case's wall time.

``--bench`` runs ``benchmarks/bench_speed.py``'s ``http`` case (``agc-vln bench --methods
agc-vln`` through ``agc-vln serve`` + litellm); ``--baseline DIR`` runs it for the checkout
in ``DIR`` as well (its own ``agc_agents``), alternating, so before and after share the
machine's load. The 1-minute load average is given with every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))
from perf_doc import machine, write_section  # noqa: E402


def _median_ms(fn, n: int, clock=time.thread_time) -> float:
    times = []
    for _ in range(n):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return 1000.0 * statistics.median(times)


def per_call(n: int) -> list[tuple[str, float, str]]:
    """(part, CPU ms per call, where) for one locate query's path."""
    from vlm_throughput import make_requests

    from agc_agents.vlm import LiteLLMClient, encode_image
    from agc_agents.vlm.server import serve

    prompt, image = make_requests(1)["locate"][0]
    proc = subprocess.Popen(  # the real server in its own process, as the bench uses it
        [sys.executable, "-m", "agc_agents.cli", "serve", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        url = line[line.find("http://") :].split()[0]
        client = LiteLLMClient("openai/agc-offline", api_base=url)
        for _ in range(3):
            assert client.query("locate", prompt, [image]).ok
        encode_ms = _median_ms(lambda: encode_image(image, client.jpeg_quality), n)
        time.sleep(0.5)
        t0 = time.process_time()  # this process only: client thread + litellm's logging
        for _ in range(n):
            client.query("locate", prompt, [image])
        time.sleep(1.0)  # let litellm's background logging finish
        query_ms = 1000.0 * (time.process_time() - t0) / n
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    # the server's side of the same request, in process (no socket)
    srv = serve("127.0.0.1", 0)
    try:
        body = json.dumps(
            {"model": "agc-offline", "messages": client.messages(prompt, [image])}
        ).encode()
        srv.handle_chat(body)
        server_ms = _median_ms(lambda: srv.handle_chat(body), n)
        respond_ms = _median_ms(lambda: srv.responder.respond("locate", prompt, [image]), n)
    finally:
        srv.server_close()
    return [
        ("client: JPEG + base64 encoding", encode_ms, "bench process"),
        (
            "client: litellm (request, response, cost, logging thread)",
            query_ms - encode_ms,
            "bench process",
        ),
        ("client: whole `LiteLLMClient.query`", query_ms, "bench process"),
        ("server: JSON, base64, image decode", server_ms - respond_ms, "server process"),
        ("server: offline responder (`locate`)", respond_ms, "server process"),
        ("server: whole request", server_ms, "server process"),
    ]


def bench_case(tree: Path) -> dict:
    """bench_speed's http case run with ``tree``'s agc_agents (cwd and PYTHONPATH)."""
    code = (
        "import json, sys; sys.path.insert(0, sys.argv[1]); import bench_speed; "
        "print('RESULT ' + json.dumps(bench_speed.run_case('http', False, None)))"
    )
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run(
        [sys.executable, "-c", code, str(ROOT / "benchmarks")],
        cwd=str(tree),
        env=env,
        capture_output=True,
        text=True,
    )
    for line in out.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT ") :])
    raise RuntimeError(f"the http case failed in {tree}:\n{out.stderr[-3000:]}")


def render(parts, load, benches, n) -> str:
    lines = [
        "## The HTTP path (`python benchmarks/http_path.py`)",
        "",
        f"Machine: {machine()}; 1-minute load average {load:.1f} at the start. CPU ms per "
        f"`locate` query (median of {n}, 1280 x 960 render, sequential), by where it is "
        "spent. The bench process also runs every episode's simulation when the model is "
        "remote (the `threads` executor), so the client's share is what the HTTP case "
        "adds to the process that bounds its wall time; the server runs beside it.",
        "",
        "| part | CPU ms / call | process |",
        "|---|---|---|",
    ]
    lines += [f"| {name} | {ms:.1f} | {where} |" for name, ms, where in parts]
    if benches:
        lines += [
            "",
            "`agc-vln bench --methods agc-vln --vlm openai/agc-offline --api-base ...` "
            "(100 episodes, bench_speed's `http` case), each checkout in turn:",
            "",
            "| checkout | wall (s) | episodes | errors | CPU s / episode (bench + server) "
            "| load avg | target 180 s |",
            "|---|---|---|---|---|---|---|",
        ]
        for label, r in benches:
            cpu = r["cpu_s"] / max(1, r["episodes"])
            met = "met" if r["wall_s"] <= 180.0 else "missed"
            lines.append(
                f"| {label} | {r['wall_s']:.1f} | {r['episodes']} | {r['errors']} | {cpu:.2f} "
                f"| {r['load'][0]:.1f}-{r['load'][1]:.1f} | {met} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=40, help="calls per measured part")
    ap.add_argument("--bench", action="store_true", help="also run the http bench case")
    ap.add_argument("--baseline", type=Path, default=None, help="another checkout, with --bench")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    parts = per_call(args.calls)
    for name, ms, where in parts:
        print(f"{name}: {ms:.1f} ms ({where})", flush=True)
    benches = []
    if args.bench:
        trees = [("this branch", ROOT)]
        if args.baseline is not None:
            trees.insert(0, (f"baseline ({args.baseline.resolve().name})", args.baseline.resolve()))
        for label, tree in trees:
            r = bench_case(tree)
            print(f"{label}: {r['wall_s']:.1f} s, load {r['load']}", flush=True)
            benches.append((label, r))
    text = render(parts, load, benches, args.calls)
    print(text)
    if not args.no_write:
        write_section("http-path", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
