"""Town loading: import + dressing time cold and from the disk cache, raster memory and
the first frame, for Town10HD, Town01, a procedural town and a long highway.

    python benchmarks/town_load.py            # writes the "towns" section of docs/performance.md

Each measurement runs in a fresh process (so nothing is cached in memory) against a
fresh disk cache (``AGC_VLN_CACHE`` in a temporary folder): "cold" builds the town,
"cached" reads what the cold run stored, as a second bench worker would. Times are CPU
seconds of the process (what a load costs on an idle machine; wall time on the shared
reference machine mostly measures the other jobs) with the wall time and the load
average beside them. Target: a town of 100,000 m2 of driving lanes in <= 3 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perf_doc import machine, write_section  # noqa: E402

HIGHWAY_LENGTH = 4400.0  # m: about 100,000 m2 of driving lanes

_CHILD = r"""
import json, os, resource, sys, time, warnings
warnings.simplefilter("ignore")

def rss():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024

spec, what = sys.argv[1], sys.argv[2]
import agc_env, agc_env.town, agc_env.town.procedural  # imports are not the town's cost
base = rss()
c, w = time.process_time(), time.perf_counter()
town = agc_env.load_town(spec)
out = {"load_cpu": time.process_time() - c, "load_wall": time.perf_counter() - w,
       "driving_area": town.report.driving_area if town.report else town.surface_area(),
       "town_mb": rss() - base}
if what == "frame":
    from agc_env.env import AirGroundEnv
    from agc_env.scenario import make_suite
    scenario = make_suite(town, n=1, seed=0, difficulty="easy")[0]
    before = rss()
    c, w = time.process_time(), time.perf_counter()
    env = AirGroundEnv(scenario=scenario)
    env.reset(seed=0)
    out.update(frame_cpu=time.process_time() - c, frame_wall=time.perf_counter() - w,
               env_mb=rss() - before)
print(json.dumps(out))
"""


def run(spec: str, what: str, cache: str) -> dict:
    env = {**os.environ, "AGC_VLN_CACHE": cache}
    res = subprocess.run(
        [sys.executable, "-c", _CHILD, spec, what],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)

    from agc_env.town.xodr_writer import highway_map

    tmp = Path(tempfile.mkdtemp(prefix="agc-town-load-"))
    highway = tmp / "Highway.xodr"
    highway.write_text(highway_map(HIGHWAY_LENGTH))
    towns = [
        ("Town10HD", "town10hd"),
        ("Town01", "town01"),
        ("procedural 8x7 blocks", "procedural:11:8x7"),
        (f"highway, {HIGHWAY_LENGTH / 1000:.1f} km (synthetic .xodr)", str(highway)),
    ]
    rows = []
    for label, spec in towns:
        cache = str(tmp / f"cache-{len(rows)}")
        cold = run(spec, "load", cache)
        cached = run(spec, "frame", cache)
        rows.append(
            f"| {label} | {cold['driving_area']:,.0f} | {cold['load_cpu']:.2f} "
            f"({cold['load_wall']:.1f}) | {cached['load_cpu']:.2f} ({cached['load_wall']:.1f}) "
            f"| {cold['town_mb']:.0f} | {cached['frame_cpu']:.2f} ({cached['frame_wall']:.1f}) "
            f"| {cached['env_mb']:.0f} |"
        )
        print(rows[-1], flush=True)
    load = os.getloadavg()
    body = "\n".join(
        [
            "## Town loading (`python benchmarks/town_load.py`)",
            "",
            f"Machine: {machine()}; load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}"
            f" while measuring ({time.strftime('%Y-%m-%d')}).",
            "",
            "CPU seconds in a fresh process (after its Python imports), wall seconds in "
            "brackets. *cold*: OpenDRIVE import (or generation) and dressing, stored in the "
            "disk cache; *cached*: the same town read back by another process. *first "
            "frame*: a new env on the cached town up to the first observation of reset "
            "(static raster and both cameras' first capture); *memory*: resident growth.",
            "",
            "| town | driving area (m2) | cold load (s) | cached load (s) | town memory (MB) "
            "| env + first frame (s) | env memory (MB) |",
            "|---|---|---|---|---|---|---|",
            *rows,
        ]
    )
    print(body)
    if not args.no_write:
        write_section("towns", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
