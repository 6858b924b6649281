"""What moving traffic and pedestrians cost: env steps with and without them, in one run.

    python benchmarks/traffic_speed.py     # writes the "traffic" section of docs/performance.md

The budget (issue "A world that varies"): 30 moving cars and 30 pedestrians add at most
15 % to an env step with both cameras at the decision rate (1/3 Hz). The cases are run
interleaved (off, on, off, on, ...) on Town10HD episode 0 and the medians compared, so
that the load of a shared machine affects both alike; the load average is printed too.
The breakdown says where the cost goes: the models' decisions (cars, pedestrians), the
extra drawing in the cameras, the bodies in the physics.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from env_speed import steps_per_second  # noqa: E402
from perf_doc import machine, write_section  # noqa: E402


def median_time(fn, n: int) -> float:
    """Median processor time of ``n`` calls of ``fn``, seconds (the wall time of a shared
    machine measures the other jobs)."""
    times = []
    for _ in range(n):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return float(np.median(times))


def reference_warp_ms() -> float:
    """One cv2.warpAffine to 1280x960 from a Town10HD-sized raster, ms of processor time on
    one thread (cv2's threads would add up in processor time)."""
    import cv2

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        src = np.zeros((3120, 3264, 4), np.uint8)
        m = np.array([[0.5, 0.0, 10.0], [0.0, 0.5, 10.0]])
        return median_time(lambda: cv2.warpAffine(src, m, (1280, 960)), 20) * 1e3
    finally:
        cv2.setNumThreads(threads)


def profile_rows(steps: int, top: int = 14) -> list[tuple[str, float, float]]:
    """What 30 cars and 30 pedestrians add to the env step with both cameras at 1/3 Hz,
    by function: cProfile (processor time) of ``steps`` steps with and without them;
    rows ``(function, extra own time per step in us, extra calls per step)``, largest
    first."""
    import cProfile
    import pstats

    import agc_env

    cams = {"uav_camera.rate_hz": 1 / 3, "ugv_camera.rate_hz": 1 / 3}
    own: dict[int, dict[str, tuple[float, float]]] = {}
    for n in (30, 0):
        env = agc_env.parallel_env(
            appearance="fixed",
            config_overrides={**cams, "traffic.cars": n, "traffic.pedestrians": n},
        )
        steps_per_second(env, 300)  # warm: raster tiles, scene, networks
        prof = cProfile.Profile(time.process_time)
        prof.enable()
        steps_per_second(env, steps)
        prof.disable()
        stats = pstats.Stats(prof).stats  # (file, line, name) -> (cc, nc, tt, ct, callers)
        own[n] = {}
        for (file, line, name), (_, calls, tt, _, _) in stats.items():
            where = f"{Path(file).name}:{line}({name})" if line else name
            own[n][where] = (tt, calls)
    rows = []
    for where, (tt, calls) in own[30].items():
        tt0, calls0 = own[0].get(where, (0.0, 0))
        rows.append((where, (tt - tt0) / steps * 1e6, (calls - calls0) / steps))
    rows.sort(key=lambda r: -r[1])
    return rows[:top]


def parts(frames: int = 15) -> dict[str, float]:
    """Where 30 cars' and 30 pedestrians' cost goes, in processor time: one decision of
    each model (us), and the extra drawing of each camera (ms; the traffic in view at a
    new pose every frame, as in an episode, against the same frame without it,
    interleaved)."""
    import dataclasses

    from agc_env.simulation import _ahead, _near_footprint
    from agc_env.traffic.traffic import ugv_box

    env = make_env(1 / 3, 30, 30)
    env.reset(seed=0)
    steps_per_second(env, 600)
    sim = env.sim
    traffic = sim.traffic
    ugv = ugv_box(sim.car)
    fleet, crowd = traffic.fleet, traffic.crowd
    keep = {id(fleet.net): fleet.net, id(crowd.walk): crowd.walk}  # shared, not copied

    def decide_cars():
        f = copy.deepcopy(fleet, dict(keep))
        t = time.process_time()
        f.update(traffic.T, ugv, crowd.stops())
        return time.process_time() - t

    def decide_peds():
        c = copy.deepcopy(crowd, dict(keep))
        t = time.process_time()
        c.update(traffic.T_people, ugv, fleet)
        return time.process_time() - t

    out = {
        "cars_us": float(np.median([decide_cars() for _ in range(60)])) * 1e6,
        "peds_us": float(np.median([decide_peds() for _ in range(60)])) * 1e6,
        "every": traffic.every,
        "ped_every": traffic.ped_every,
        "T": traffic.T,
        "T_people": traffic.T_people,
    }
    x, y, z = sim.drone.position
    pose = (x, y, z, sim.drone.yaw)
    base = [*sim.static_vehicles, sim.ugv_vehicle()]
    moves = iter(range(10**9))  # a new pose per frame: cameras reuse a frame for a still pose

    def down(extra):
        k = next(moves) * 1e-3
        return sim.down_cam.render(sim.raster, sim.scene_town, base + extra, (x + k, *pose[1:]))

    def fwd(extra):
        k = next(moves) * 1e-3
        cx, cy, cyaw = sim.car.pose
        return sim.fwd_cam.render(sim.raster, sim.scene_town, base[:-1] + extra, (cx + k, cy, cyaw))

    def moved(vehicles):  # the traffic a little further on: nothing cached fits it
        k = next(moves) * 1e-4
        return [dataclasses.replace(v, x=v.x + k) for v in vehicles]

    seen = {
        "down": sim.traffic_vehicles(_near_footprint(sim.down_cam.footprint(pose), 4.0)),
        "fwd": sim.traffic_vehicles(_ahead(sim.car.pose, sim.fwd_cam.fov)),
    }
    for name, frame in (("down", down), ("fwd", fwd)):
        pairs = []
        for _ in range(frames):
            with_them = moved(seen[name])
            bare = median_time(lambda fr=frame: fr([]), 1)
            pairs.append((bare, median_time(lambda fr=frame, f=with_them: fr(f), 1)))
        without, with_them = np.median(pairs, axis=0) * 1e3
        out[f"{name}_ms"] = (float(without), float(with_them))
        out[f"{name}_seen"] = len(seen[name])
    return out


def make_env(cams: float, cars: int | None, pedestrians: int | None, density="moderate"):
    import agc_env

    return agc_env.parallel_env(
        config_overrides={
            "uav_camera.rate_hz": cams,
            "ugv_camera.rate_hz": cams,
            "traffic.density": density,
            "traffic.cars": cars,
            "traffic.pedestrians": pedestrians,
        }
    )


def traffic_flow(env) -> tuple:
    """Cars, pedestrians, mean car speed, share of cars standing, median car distance
    and pedestrian crossings over one episode with the UGV braking at its start."""
    from agc_env.traffic.cars import DRIVING
    from agc_env.traffic.pedestrians import CROSS

    env.reset(seed=0)
    sim = env.sim
    fleet, crowd = sim.traffic.fleet, sim.traffic.crowd
    stand = {"uav": np.zeros(4, np.float32), "ugv": np.array([0.0, 0.0, 1.0], np.float32)}
    speeds, standing, crossings = [], [], 0
    distance = np.zeros(fleet.n)
    was_crossing = crowd.state == CROSS
    while env.agents:
        env.step(stand)
        if sim.step_count % sim.traffic.every == 0:
            moving = fleet.state == DRIVING
            speeds.append(fleet.v[moving].mean())
            standing.append((fleet.v[moving] < 0.1).mean())
            distance += fleet.v * sim.traffic.T
            now = crowd.state == CROSS
            crossings += int((now & ~was_crossing).sum())
            was_crossing = now
    return (sim.traffic.n_cars - len(fleet.spots), crowd.n, float(np.mean(speeds)),
            float(np.mean(standing)), float(np.median(distance)), crossings)  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=6000, help="env steps per case and round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument(
        "--parts", action="store_true", help="only where the cost goes, as warps (printed)"
    )
    ap.add_argument(
        "--profile", action="store_true", help="only what the traffic adds, by function (printed)"
    )
    args = ap.parse_args(argv)
    if args.profile:
        load_before = os.getloadavg()[0]
        rows = profile_rows(min(args.steps, 6000))
        print(f"load average {load_before:.1f} / {os.getloadavg()[0]:.1f}")
        print("| function (own time) | extra per step | extra calls per step |")
        print("|---|---|---|")
        for where, us, calls in rows:
            print(f"| `{where}` | {us:.1f} us | {calls:.2f} |")
        return 0
    if args.parts:
        load_before = os.getloadavg()[0]
        warp_ms = reference_warp_ms()
        got = parts()
        print(
            f"load average {load_before:.1f} / {os.getloadavg()[0]:.1f}; one warp {warp_ms:.2f} ms"
        )
        for key, value in got.items():
            print(key, value)
        print(f"cars decision {got['cars_us'] / 1e3 / warp_ms:.3f} warps")
        print(f"pedestrians decision {got['peds_us'] / 1e3 / warp_ms:.3f} warps")
        for name in ("down", "fwd"):
            a, b = got[f"{name}_ms"]
            print(f"{name} extra {(b - a) / warp_ms:.3f} warps ({b - a:.2f} ms)")
        return 0

    from agc_env.town import load_town
    from agc_env.traffic import LaneNetwork, WalkNetwork

    load_before = os.getloadavg()[0]
    rows = []
    town = load_town("town10hd")
    t0 = time.perf_counter()
    LaneNetwork(town)
    lanes_ms = (time.perf_counter() - t0) * 1e3
    t0 = time.perf_counter()
    WalkNetwork(town)
    walk_ms = (time.perf_counter() - t0) * 1e3

    # reference operations, to read the numbers on another machine
    a, b = np.ones(30), np.ones(30)
    add_us = median_time(lambda: a + b, 2000) * 1e6
    warp_ms = reference_warp_ms()

    cases = {
        "off": (0, 0, "off"),
        "30 cars, 30 pedestrians": (30, 30, "moderate"),
        "default (moderate: 31 cars, 30 pedestrians)": (None, None, "moderate"),
        "heavy": (None, None, "heavy"),
    }
    results: dict[tuple[str, float], list[float]] = {}
    for cams in (1 / 3, 0.0):
        envs = {name: make_env(cams, *spec) for name, spec in cases.items()}
        for _ in range(args.rounds):
            for name, env in envs.items():
                results.setdefault((name, cams), []).append(steps_per_second(env, args.steps))
    sps = {k: float(np.median(v)) for k, v in results.items()}

    def cost(name: str, cams: float) -> str:
        on, off = sps[(name, cams)], sps[("off", cams)]
        return f"{on:,.0f} ({(off / on - 1) * 100:+.1f} %, {(1 / on - 1 / off) * 1e6:+.0f} us)"

    for name in cases:
        rows.append((name, cost(name, 1 / 3), cost(name, 0.0)))

    # where the cost goes: one decision of each model, the cameras' extra drawing
    got = parts()
    cars_us, peds_us = got["cars_us"], got["peds_us"]
    down_ms, fwd_ms = got["down_ms"], got["fwd_ms"]
    per_step_model = cars_us / got["every"] + peds_us / got["ped_every"]
    per_step_draw = ((down_ms[1] - down_ms[0]) + (fwd_ms[1] - fwd_ms[0])) * 1e3 / 60

    flow = {name: traffic_flow(make_env(0.0, *spec)) for name, spec in cases.items()
            if name != "off"}  # fmt: skip
    load_after = os.getloadavg()[0]
    body = "\n".join(
        [
            "## Traffic and pedestrians (`python benchmarks/traffic_speed.py`)",
            "",
            f"Machine: {machine()}; 1-minute load average {load_before:.1f} before, "
            f"{load_after:.1f} after (2 cores: above 2, other jobs share them and every "
            f"figure is inflated). Reference operations in this run: a numpy add of 30 "
            f"floats {add_us:.2f} us, one cv2.warpAffine to 1280x960 {warp_ms:.1f} ms (processor "
            "time, one thread, as every figure below).",
            "",
            "Env steps/s on Town10HD episode 0, medians of "
            f"{args.rounds} interleaved rounds of {args.steps:,} steps; in brackets the cost "
            "against traffic off, in percent and in microseconds per step. Budget: 30 cars "
            "and 30 pedestrians at most +15 % with both cameras at 1/3 Hz.",
            "",
            "| traffic | both cameras at 1/3 Hz | cameras off |",
            "|---|---|---|",
            *[f"| {k} | {a} | {b} |" for k, a, b in rows],
            "",
            "Where it goes (30 cars and 30 pedestrians; the cars decide at "
            f"{1 / got['T']:g} Hz, every {got['every']} physics steps, the pedestrians "
            f"at {1 / got['T_people']:g} Hz; frames with the traffic in view at a new pose "
            "each, as in an episode):",
            "",
            "| part | cost |",
            "|---|---|",
            f"| one decision of the cars | {cars_us:,.0f} us "
            f"({cars_us / add_us:,.0f} numpy adds) |",
            f"| one decision of the pedestrians | {peds_us:,.0f} us "
            f"({peds_us / add_us:,.0f} numpy adds) |",
            f"| both, per physics step | {per_step_model:.0f} us |",
            f"| downward frame, {got['down_seen']} traffic objects in view | "
            f"{down_ms[0]:.1f} -> {down_ms[1]:.1f} ms |",
            f"| forward frame, {got['fwd_seen']} traffic objects in view | "
            f"{fwd_ms[0]:.1f} -> {fwd_ms[1]:.1f} ms |",
            f"| extra drawing per step at 1/3 Hz | {per_step_draw:.0f} us |",
            f"| lane network of Town10HD, built once per process | {lanes_ms:.0f} ms |",
            f"| walkway network of Town10HD, built once per process | {walk_ms:.0f} ms |",
            "",
            "How the traffic flows over one 180 s episode (the UGV standing at its start): "
            "mean speed of the moving cars, share of them standing (queued at a junction, "
            "a crosswalk or behind another car), distance a car covers (median), "
            "pedestrians' crossings started.",
            "",
            "| traffic | cars, pedestrians | mean speed | standing | car distance | crossings |",
            "|---|---|---|---|---|---|",
            *[
                f"| {k} | {v[0]}, {v[1]} | {v[2]:.1f} m/s | {v[3]:.0%} | {v[4]:.0f} m | {v[5]} |"
                for k, v in flow.items()
            ],  # fmt: skip
        ]
    )
    print(body)
    if not args.no_write:
        write_section("traffic", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
