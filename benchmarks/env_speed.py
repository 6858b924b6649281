"""Simulator speed: env steps/s, camera render times, load times and memory.

    python benchmarks/env_speed.py            # writes the "env" section of docs/performance.md

Targets from the simulator issue (on the 2-core reference machine): >= 20,000 steps/s
with cameras at the decision rate (1/3 Hz), >= 200 steps/s with both cameras captured
every step, downward view <= 5 ms, forward view <= 8 ms, <= 300 MB resident per env.
"""

from __future__ import annotations

import argparse
import gc
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perf_doc import machine, write_section  # noqa: E402


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def timed(fn, repeat: int) -> float:
    """Median seconds of ``fn()`` over ``repeat`` calls (after one warm-up)."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def steps_per_second(env, n: int) -> float:
    env.reset(seed=0)
    actions = {
        "uav": np.array([0.3, 0.2, 0.0, 0.1], np.float32),
        "ugv": np.array([0.5, 0.1, 0.0], np.float32),
    }
    t0 = time.perf_counter()
    done = 0
    while done < n:
        if not env.agents:
            env.reset(seed=0)
        env.step(actions)
        done += 1
    return n / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)

    import agc_env
    from agc_env.scenario import get_scenario
    from agc_env.sensors import TownRaster

    rows = []
    base_rss = rss_mb()
    t0 = time.perf_counter()
    town = agc_env.load_town("town10hd")
    rows.append(
        (
            "Town10HD import (parse + dressing), first load",
            f"{(time.perf_counter() - t0) * 1e3:.0f} ms",
        )
    )
    t0 = time.perf_counter()
    TownRaster.for_town(town, 0.1)
    rows.append(
        ("static raster at 0.1 m/px, built once", f"{(time.perf_counter() - t0) * 1e3:.0f} ms")
    )
    get_scenario("town10hd", 0)

    decision = agc_env.parallel_env(
        config_overrides={"uav_camera.rate_hz": 1 / 3, "ugv_camera.rate_hz": 1 / 3}
    )
    decision.reset(seed=0)
    rss_one = rss_mb() - base_rss
    sps_decision = steps_per_second(decision, args.steps)
    rows.append(("env steps/s, both cameras at 1/3 Hz (target >= 20,000)", f"{sps_decision:,.0f}"))

    off = agc_env.parallel_env(config_overrides={"uav_camera.rate_hz": 0, "ugv_camera.rate_hz": 0})
    rows.append(("env steps/s, cameras off", f"{steps_per_second(off, args.steps):,.0f}"))

    every = agc_env.parallel_env(
        config_overrides={"uav_camera.rate_hz": 20, "ugv_camera.rate_hz": 20}
    )
    sps_every = steps_per_second(every, 300)
    rows.append(("env steps/s, both cameras every step (target >= 200)", f"{sps_every:,.0f}"))

    sim = decision.sim
    vehicles = [*sim.static_vehicles, sim.ugv_vehicle()]
    moves = iter(range(10**9))  # a new pose per frame: cameras reuse a frame for a still pose

    def down(alt: float):
        x, y, _, yaw = sim.scenario.uav_start
        k = next(moves) * 0.01
        return sim.down_cam.render(sim.raster, sim.town, vehicles, (x + k, y, alt, yaw + k / 50))

    def fwd():
        x, y, yaw = sim.car.pose
        k = next(moves) * 0.01
        return sim.fwd_cam.render(sim.raster, sim.town, sim.static_vehicles, (x + k, y, yaw))

    down_ms = {}
    for alt in (30, 60, 120):
        down_ms[alt] = ms = timed(lambda a=alt: down(a), 30) * 1e3
        rows.append((f"downward view 1280x960 at {alt} m (target <= 5 ms)", f"{ms:.1f} ms"))
    fwd_ms = timed(fwd, 30) * 1e3
    rows.append(("forward view 960x540 (target <= 8 ms)", f"{fwd_ms:.1f} ms"))
    step_ms = timed(lambda: sim.step((0, 0, 0, 0), (0.3, 0, 0)), 2000) * 1e6
    rows.append(("Simulation.step without captures", f"{step_ms:.1f} us"))
    gc.collect()
    rows.append(
        (
            "resident memory of the first env (incl. town and raster; target <= 300 MB)",
            f"{rss_one:.0f} MB",
        )
    )
    rows.append(("resident memory of the process with 3 envs", f"{rss_mb():.0f} MB"))

    body = "\n".join(
        [
            "## Simulator (`python benchmarks/env_speed.py`)",
            "",
            f"Machine: {machine()}.",
            "",
            "| measure | value |",
            "|---|---|",
            *[f"| {k} | {v} |" for k, v in rows],
            "",
            # Why the 1/3 Hz target cannot be met by the steps alone: the captures' own cost.
            f"At 1/3 Hz both cameras capture once per 60 steps: {down_ms[60]:.1f} + "
            f"{fwd_ms:.1f} ms, i.e. {(down_ms[60] + fwd_ms) / 60 * 1e3:.0f} us per step on "
            "average before any physics, which alone caps the rate at "
            f"{60 / (down_ms[60] + fwd_ms) * 1e3:,.0f} steps/s. The benchmark's methods "
            "switch off the cameras their policies never read (see docs/metrics.md).",
        ]
    )
    print(body)
    if not args.no_write:
        write_section("env", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
