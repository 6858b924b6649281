"""Offline VLM throughput: replies/s in process and through HTTP + litellm.

    python benchmarks/vlm_throughput.py            # writes the "vlm" section of docs/performance.md
    python benchmarks/vlm_throughput.py --no-write # print only

Images are simulator renders of Town10HD at 60 m (1280 x 960 downward camera), a target
truck with distractors; plan_path images carry the car_goal_line annotation. The HTTP
path is ``LiteLLMClient("openai/agc-offline")`` against ``agc_agents.vlm.server`` on
127.0.0.1 (JPEG quality 85), sequentially and with 2 client threads.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
# The repository first: an editable install may expose agc_env as a namespace package,
# whose package data importlib.resources cannot read.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from perf_doc import machine, write_section  # noqa: E402

from agc_agents.shared_map import annotate  # noqa: E402
from agc_agents.vlm import LiteLLMClient, OfflineVLM, prompts  # noqa: E402
from agc_agents.vlm.server import serve  # noqa: E402


def make_requests(n_scenes: int = 6, seed: int = 0) -> dict[str, list[tuple[str, np.ndarray]]]:
    """(prompt, image) pairs per task from simulator renders."""
    from agc_env.config import DownwardCameraConfig
    from agc_env.scenario import dress_scene, lane_heading_at, make_target, write_instruction
    from agc_env.sensors.downward import DownwardCamera
    from agc_env.sensors.raster import TownRaster
    from agc_env.town import load_town

    town = load_town("town10hd")
    raster = TownRaster.for_town(town, 0.1)
    cam = DownwardCamera(DownwardCameraConfig())
    rng = np.random.default_rng(seed)
    lanes = [p for cl in town.centerlines if not cl.junction for p in cl.points[::5]]
    out: dict[str, list] = {"locate": [], "locate_planar": [], "plan_path": [], "drive_fpv": []}
    size = (cam.width, cam.height)
    for _ in range(n_scenes):
        x, y = lanes[int(rng.integers(len(lanes)))]
        heading, _ = lane_heading_at(town, x, y)
        target, kind = make_target(rng, (x, y), heading)
        others = dress_scene(town, rng, target, [])
        instr = write_instruction(town, target, kind, rng)
        pose = (
            x + rng.uniform(-20, 20),
            y + rng.uniform(-15, 15),
            60.0,
            float(rng.uniform(-math.pi, math.pi)),
        )
        img = cam.render(raster, town, [target, *others], pose)
        out["locate"].append((prompts.locate(instr, size), img))
        out["locate_planar"].append((prompts.locate_planar(instr, size), img))
        sx, sy = lanes[int(rng.integers(len(lanes)))]
        car_px, goal_px = cam.world_to_pixel(pose, np.array([[sx, sy], [x, y]]))
        car_px = np.clip(car_px, 30, [size[0] - 30, size[1] - 30])
        shown = annotate(img, "car_goal_line", tuple(car_px), tuple(goal_px))
        out["plan_path"].append(
            (prompts.plan_path(size, "car_goal_line", tuple(car_px), tuple(goal_px)), shown)
        )
        fpv = np.full((540, 960, 3), (150, 190, 230), np.uint8)
        fpv[270:] = img[480:750, 160:1120]  # a forward-camera-sized stand-in
        out["drive_fpv"].append((prompts.drive_fpv(instr, (960, 540), 40.0, 20.0), fpv))
    return out


def bench_in_process(reqs, repeats: int = 5) -> dict[str, dict[str, float]]:
    vlm = OfflineVLM()
    res = {}
    for task, items in reqs.items():
        vlm.respond(task, items[0][0], [items[0][1]])  # warm up
        lat, cpu = [], []
        for _ in range(repeats):
            for p, img in items:
                t0, c0 = time.perf_counter(), time.process_time()
                vlm.respond(task, p, [img])
                lat.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
        res[task] = {
            "replies_per_s": len(lat) / sum(lat),
            "median_ms": 1000 * float(np.median(lat)),
            "p95_ms": 1000 * float(np.percentile(lat, 95)),
            "cpu_ms": 1000 * float(np.median(cpu)),
        }
    return res


def bench_http(reqs, threads: int, repeats: int = 2) -> dict[str, float]:
    srv = serve("127.0.0.1", 0)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    url = f"http://127.0.0.1:{srv.server_address[1]}/v1"
    client = LiteLLMClient("openai/agc-offline", api_base=url, retries=0, timeout=60)
    try:
        client.query("locate", reqs["locate"][0][0], [reqs["locate"][0][1]])  # warm up
        res = {}
        for task, items in reqs.items():
            jobs = [(p, img) for _ in range(repeats) for p, img in items]
            t0 = time.perf_counter()
            with ThreadPoolExecutor(threads) as ex:
                replies = list(ex.map(lambda j, t=task: client.query(t, j[0], [j[1]]), jobs))
            dt = time.perf_counter() - t0
            assert all(
                r.error is None or r.error.kind in ("no_json", "wrong_count") for r in replies
            ), [r.error for r in replies if r.error][:1]
            res[task] = len(jobs) / dt
        return res
    finally:
        srv.shutdown()
        srv.server_close()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    t0 = time.perf_counter()
    load = os.getloadavg()[0]
    reqs = make_requests()
    local = bench_in_process(reqs)
    http1 = bench_http(reqs, 1)
    http2 = bench_http(reqs, 2)
    lines = [
        "## VLM layer (offline responder)",
        "",
        "`python benchmarks/vlm_throughput.py`: simulator renders of Town10HD at 60 m, "
        "1280 x 960 (plan_path with the car_goal_line annotation). "
        f"Machine: {machine()}; 1-minute load average {load:.1f} when it started (other "
        "jobs on the cores slow every column).",
        "",
        "| task | in process, replies/s | median ms | p95 ms | CPU ms (median) "
        "| HTTP + litellm, replies/s (1 thread) | (2 threads) |",
        "|---|---|---|---|---|---|---|",
    ]
    for task in reqs:
        r = local[task]
        lines.append(
            f"| {task} | {r['replies_per_s']:.1f} | {r['median_ms']:.1f} | {r['p95_ms']:.1f} "
            f"| {r['cpu_ms']:.1f} | {http1[task]:.1f} | {http2[task]:.1f} |"
        )
    lines += [
        "",
        "CPU ms is the responder's processor time per reply (all threads), the figure least "
        "changed by other jobs on the machine. The HTTP path adds JPEG encoding, base64, "
        "JSON and litellm's client overhead to the same perception work.",
    ]
    body = "\n".join(lines)
    print(body)
    print(f"\n(total {time.perf_counter() - t0:.0f} s)")
    if "--no-write" not in argv:
        write_section("vlm", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
