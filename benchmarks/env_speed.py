"""Simulator speed: cameras against one cv2.warpAffine, env steps/s, RL views, start-up,
large towns and memory.

    python benchmarks/env_speed.py            # writes the "env" section of docs/performance.md
    python benchmarks/env_speed.py --check    # the regression guard (CI): camera ratios
    python benchmarks/env_speed.py --check --update   # re-commit the guard's figures

The machine is shared and its speed varies several-fold with the load, so every camera
is measured as a *ratio*: its frame's processor time divided by that of one
``cv2.warpAffine`` producing an image of the same size from the same raster, the two
timed alternately with cv2 on one thread (the fastest run of each). ``--check``
compares each ratio with the committed figure in ``env_speed_baseline.json`` and fails
when one is more than 25 % worse.
Targets (issue "Performance"): each camera within 1.5x of its warpAffine; both cameras
every step >= 150 steps/s; the Gymnasium views at 64x64 and 84x84 >= 3,000 steps/s; a
bench worker's first episode begins within 1 s; a 100,000 m2 town loads in <= 3 s and
an env in it stays under 400 MB.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from perf_doc import machine, write_section  # noqa: E402

HERE = Path(__file__).resolve().parent
BASELINE = HERE / "env_speed_baseline.json"
TOLERANCE = 1.25  # --check fails when a ratio is this much worse than the committed one
UAV_ACTION = np.array([0.3, 0.2, 0.0, 0.1], np.float32)  # flies and turns
UAV_STRAIGHT = np.array([0.3, 0.2, 0.0, 0.0], np.float32)  # flies, yaw stays 0
UGV_ACTION = np.array([0.5, 0.1, 0.0], np.float32)


def load() -> str:
    return f"{os.getloadavg()[0]:.1f}"


# -- cameras as ratios ------------------------------------------------------------------------


def reference_warp(raster, width: int, height: int, scale: float):
    """One cv2.warpAffine of ``width`` x ``height`` from the raster's finest level (RGBA,
    which cv2 warps faster than RGB), with a rotation (no axis-aligned shortcut) and
    ``scale`` raster pixels per output pixel."""
    _, src = raster.level(0.0)
    a, k = 0.3, scale
    h, w = src.shape[:2]
    rot = k * np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    off = np.array([w / 2, h / 2]) - rot @ np.array([width / 2, height / 2])
    m = np.column_stack([rot, off])  # output pixel -> source pixel, centred in the town
    dst = np.empty((height, width, src.shape[2]), np.uint8)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP

    def run():
        cv2.warpAffine(src, m, (width, height), dst=dst, flags=flags)

    return run


def ratio(frame, reference, pairs: int) -> tuple[float, float, float]:
    """Frame cost / reference cost: the two timed alternately ``pairs`` times in
    processor time with cv2 on one thread (as in a bench worker, one per core), each
    cost the fastest of its runs (the run least disturbed by other jobs: on a shared
    machine this moves much less than medians or wall times). Returns the ratio and the
    two costs (ms)."""
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        frame()
        reference()
        fs, ws = [], []
        for _ in range(pairs):
            c0 = time.process_time()
            reference()
            c1 = time.process_time()
            frame()
            c2 = time.process_time()
            ws.append(c1 - c0)
            fs.append(c2 - c1)
    finally:
        cv2.setNumThreads(threads)
    f, w = min(fs), max(min(ws), 1e-6)
    return f / w, f * 1e3, w * 1e3


def camera_cases(sim):
    """name -> (frame function, width, height, scale of its reference warp)."""
    vehicles = [*sim.static_vehicles, sim.ugv_vehicle()]
    moves = iter(range(10**9))  # a new pose per frame: cameras reuse a frame for a still pose
    down, fwd = sim.down_cam, sim.fwd_cam
    x, y, _, _ = sim.scenario.uav_start

    def downward(alt: float, turning: bool):
        def frame():
            k = next(moves) * 0.01
            yaw = 0.4 + k / 50 if turning else 0.0
            return down.render(sim.raster, sim.town, vehicles, (x + k, y, alt, yaw))

        gsd = down.gsd(alt)
        return frame, down.width, down.height, gsd / sim.raster.level(gsd)[0]

    def forward():
        cx, cy, cyaw = sim.car.pose
        k = next(moves) * 0.01
        return fwd.render(sim.raster, sim.town, sim.static_vehicles, (cx + k, cy, cyaw + k / 50))

    cases = {}
    for alt in (30, 60, 120):
        cases[f"downward {down.width}x{down.height} at {alt} m, yaw 0"] = downward(alt, False)
    for alt in (30, 60, 120):
        cases[f"downward {down.width}x{down.height} at {alt} m, turning"] = downward(alt, True)
    cases[f"forward {fwd.width}x{fwd.height}"] = (forward, fwd.width, fwd.height, 1.0)
    return cases


def measure_cameras(sim, pairs: int) -> dict[str, dict[str, float]]:
    out = {}
    for name, (frame, w, h, scale) in camera_cases(sim).items():
        r, f_ms, w_ms = ratio(frame, reference_warp(sim.raster, w, h, scale), pairs)
        out[name] = {"ratio": r, "frame_ms": f_ms, "warp_ms": w_ms}
    return out


# -- steps per second ------------------------------------------------------------------------


def steps_per_second(env, n: int, uav=UAV_ACTION) -> float:
    env.reset(seed=0)
    actions = {"uav": uav, "ugv": UGV_ACTION}
    t0 = time.perf_counter()
    for _ in range(n):
        if not env.agents:
            env.reset(seed=0)
        env.step(actions)
    return n / (time.perf_counter() - t0)


def gym_steps_per_second(env_id: str, size: int, n: int, frame_skip: int | None) -> float:
    import gymnasium

    import agc_env.gym  # noqa: F401  (registers the ids)

    kwargs = {"obs_mode": "image", "image_size": size}
    if frame_skip is not None:
        kwargs["frame_skip"] = frame_skip
    env = gymnasium.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(64)]
    t0 = time.perf_counter()
    for i in range(n):
        _, _, term, trunc, _ = env.step(actions[i % 64])
        if term or trunc:
            env.reset()
    sps = n / (time.perf_counter() - t0)
    env.close()
    return sps


def ppo_rollout_steps_per_second(size: int, n_steps: int) -> tuple[float, float] | None:
    """SB3 PPO's rollout collection on UGVNav-v0 (image obs): steps/s of the rollout,
    and of the env alone over the same steps."""
    try:
        import gymnasium
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
    except ImportError:
        return None
    import agc_env.gym  # noqa: F401

    env = gymnasium.make("UGVNav-v0", obs_mode="image", image_size=size, frame_skip=1)
    times: list[float] = []

    class Clock(BaseCallback):
        def _on_rollout_start(self):
            times.append(time.perf_counter())

        def _on_rollout_end(self):
            times.append(time.perf_counter())

        def _on_step(self):
            return True

    model = PPO("CnnPolicy", env, n_steps=n_steps, batch_size=n_steps, n_epochs=1, seed=0)
    model.learn(total_timesteps=n_steps, callback=Clock())
    rollout = n_steps / (times[1] - times[0])
    env.close()
    return rollout, gym_steps_per_second("UGVNav-v0", size, n_steps, 1)


# -- start-up and large towns ------------------------------------------------------------------


def in_subprocess(code: str, env: dict | None = None) -> dict:
    """Run ``code`` in a fresh interpreter (PYTHONPATH as ours); it prints one JSON line."""
    environ = {**os.environ, **(env or {})}
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env=environ,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


WORKER = """
    import time
    t0 = time.perf_counter()
    import json, agc_env
    from agc_agents import make_team
    team = make_team("agc-vln")
    env = agc_env.parallel_env(suite="town10hd", episode=0)
    obs, infos = env.reset(seed=0)
    team.reset(infos)
    t1 = time.perf_counter()
    print(json.dumps({"begin_s": t1 - t0}))
"""

FIRST_ENV = """
    import json
    import agc_env
    def rss():
        for line in open("/proc/self/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    before = rss()
    env = agc_env.parallel_env(
        config_overrides={"uav_camera.rate_hz": 20, "ugv_camera.rate_hz": 20}
    )
    env.reset(seed=0)
    for _ in range(20):
        env.step({"uav": [0.3, 0.2, 0.0, 0.1], "ugv": [0.5, 0.1, 0.0]})
    print(json.dumps({"env_mb": rss() - before, "rss_mb": rss()}))
"""

LARGE = """
    import json, os, time, resource
    t0 = time.perf_counter()
    import agc_env
    from agc_env.town.procedural import generate_town
    t1 = time.perf_counter()
    town = generate_town(seed=1, size=(8, 8))
    t2 = time.perf_counter()
    from agc_env.sensors import DownwardCamera, ForwardCamera, TownRaster
    raster = TownRaster.for_town(town, 0.1)
    down, fwd = DownwardCamera(), ForwardCamera()
    x0, y0, x1, y1 = town.bounds
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    down.render(raster, town, [], (cx, cy, 60.0, 0.0))
    fwd.render(raster, town, [], (cx, cy, 0.0))
    t3 = time.perf_counter()
    def rss():
        for line in open("/proc/self/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    print(json.dumps({
        "import_s": t1 - t0, "generate_s": t2 - t1, "first_frames_s": t3 - t2,
        "driving_m2": town.surface_area("driving"), "extent_m": [x1 - x0, y1 - y0],
        "buildings": len(town.buildings), "trees": len(town.trees),
        "raster_full_mb": raster.shape[0] * raster.shape[1] * 4 * 4 / 3 / 2**20,
        "raster_built_mb": (
            (raster.built_bytes() + raster.ground.built_bytes()) / 2**20
            if hasattr(raster, "built_bytes")  # (a raster built whole has no tiles)
            else sum(a.nbytes for _, a in raster.levels) / 2**20
        ),
        "rss_mb": rss(),
    }))
"""


# -- the report -------------------------------------------------------------------------------


def check(sim, pairs: int, update: bool, baseline: Path = BASELINE) -> int:
    """Measure the camera ratios and compare them with the committed ones (a case that
    looks worse is measured once more before it counts: one busy moment is not a
    regression); ``update`` writes the measured ratios instead."""
    results = measure_cameras(sim, pairs)
    ratios = {k: round(v["ratio"], 3) for k, v in results.items()}
    if update or not baseline.is_file():
        baseline.write_text(json.dumps(ratios, indent=2) + "\n")
        print(f"wrote {baseline}: {ratios} (load average {load()})")
        return 0
    base = json.loads(baseline.read_text())
    cases = camera_cases(sim)
    bad = []
    for name, committed in base.items():
        got = ratios.get(name)
        if got is not None and got > committed * TOLERANCE and name in cases:
            frame, w, h, scale = cases[name]
            again = ratio(frame, reference_warp(sim.raster, w, h, scale), pairs)[0]
            got = round(min(got, again), 3)
        if got is None:
            bad.append(f"{name}: not measured")
        elif got > committed * TOLERANCE:
            bad.append(f"{name}: {got:.2f}x a warpAffine, committed {committed:.2f}x")
        print(f"{name}: {got}x (committed {committed}x)")
    print(f"load average {load()}")
    if bad:
        print("camera speed regressed by more than 25 %:\n  " + "\n  ".join(bad))
        return 1
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare camera ratios, exit 1 if worse")
    ap.add_argument("--update", action="store_true", help="with --check: rewrite the figures")
    ap.add_argument("--baseline", type=Path, default=BASELINE, help="the figures --check uses")
    ap.add_argument("--pairs", type=int, default=25, help="frame/warp pairs per camera case")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)

    import agc_env
    from agc_env.sensors import TownRaster

    if args.check:
        sim = agc_env.parallel_env(appearance="fixed").sim  # the renderer, no effects
        return check(sim, args.pairs, args.update, args.baseline)

    rows: list[tuple[str, str]] = []
    loads = [load()]
    t0 = time.perf_counter()
    town = agc_env.load_town("town10hd")
    ms = (time.perf_counter() - t0) * 1e3
    rows.append(("Town10HD import (parse + dressing)", f"{ms:.0f} ms"))
    with tempfile.TemporaryDirectory() as cold:
        os.environ["AGC_VLN_CACHE"] = cold
        t0 = time.perf_counter()
        TownRaster.build(town, 0.1).levels  # noqa: B018  (the whole raster, built)
        whole = time.perf_counter() - t0
    os.environ.pop("AGC_VLN_CACHE")
    rows.append(("Town10HD raster at 0.1 m/px, every tile built, no disk cache", f"{whole:.2f} s"))

    decision = agc_env.parallel_env(
        appearance="fixed",
        config_overrides={"uav_camera.rate_hz": 1 / 3, "ugv_camera.rate_hz": 1 / 3},
    )
    decision.reset(seed=0)
    sim = decision.sim

    cams = measure_cameras(sim, args.pairs)
    loads.append(load())
    for name, v in cams.items():
        rows.append(
            (
                f"{name} / warpAffine (target <= 1.5)",
                f"**{v['ratio']:.2f}** ({v['frame_ms']:.1f} / {v['warp_ms']:.1f} ms)",
            )
        )

    every = agc_env.parallel_env(
        appearance="fixed", config_overrides={"uav_camera.rate_hz": 20, "ugv_camera.rate_hz": 20}
    )
    for label, uav in (("turning drone", UAV_ACTION), ("drone at yaw 0", UAV_STRAIGHT)):
        sps = steps_per_second(every, 600, uav)
        name = f"env steps/s, both cameras every step, {label} (target >= 150)"
        rows.append((name, f"{sps:,.0f}"))
    rows.append(
        ("env steps/s, both cameras at 1/3 Hz", f"{steps_per_second(decision, args.steps):,.0f}")
    )
    off = agc_env.parallel_env(config_overrides={"uav_camera.rate_hz": 0, "ugv_camera.rate_hz": 0})
    rows.append(("env steps/s, cameras off", f"{steps_per_second(off, args.steps):,.0f}"))
    loads.append(load())

    for env_id in ("UGVNav-v0", "UAVSearch-v0"):
        for size in (64, 84):
            sps = gym_steps_per_second(env_id, size, 3000, 1)
            rows.append(
                (
                    f"{env_id} image {size}x{size}, an image every step (target >= 3,000)",
                    f"{sps:,.0f} steps/s",
                )
            )
    for env_id in ("UGVNav-v0", "UAVSearch-v0"):
        sps = gym_steps_per_second(env_id, 84, 1000, None)
        rows.append((f"{env_id} image 84x84, default frame_skip", f"{sps:,.0f} steps/s"))
    ppo = ppo_rollout_steps_per_second(84, 1024)
    if ppo is not None:
        rows.append(
            (
                "SB3 PPO CnnPolicy rollout collection, UGVNav-v0 image 84x84, frame_skip 1",
                f"{ppo[0]:,.0f} steps/s (env alone {ppo[1]:,.0f})",
            )
        )
    loads.append(load())

    from appearance_cost import write as write_appearance

    write_appearance(args.pairs, not args.no_write)  # its own section: effects, lighting

    begin = [in_subprocess(WORKER)["begin_s"] for _ in range(3)]
    rows.append(
        (
            "bench worker start to its first episode's reset, warm disk cache (target <= 1 s)",
            f"{min(begin):.2f} s (of 3: {', '.join(f'{b:.2f}' for b in begin)})",
        )
    )
    with tempfile.TemporaryDirectory() as cache_dir:
        cold = in_subprocess(LARGE, {"AGC_VLN_CACHE": cache_dir})
        warm = in_subprocess(LARGE, {"AGC_VLN_CACHE": cache_dir})
    rows.append(
        (
            f"procedural town ({cold['extent_m'][0]:.0f} x {cold['extent_m'][1]:.0f} m, "
            f"{cold['driving_m2']:,.0f} m2 driving, {cold['buildings']} buildings, "
            f"{cold['trees']} trees): generation",
            f"{warm['generate_s']:.1f} s",
        )
    )
    rows.append(
        (
            "  its first downward + forward frame: raster tiles built / read from disk",
            f"{cold['first_frames_s']:.2f} s / {warm['first_frames_s']:.2f} s",
        )
    )
    rows.append(
        (
            "  raster tiles in memory after those frames (the whole pyramid would be)",
            f"{warm['raster_built_mb']:.0f} MB ({warm['raster_full_mb']:.0f} MB)",
        )
    )
    rss = f"{warm['rss_mb']:.0f} MB"
    rows.append(("  resident memory of that process (target <= 400 MB)", rss))
    first = in_subprocess(FIRST_ENV)
    name = "memory of one Town10HD env after 20 steps with both cameras (process resident)"
    rows.append((name, f"{first['env_mb']:.0f} MB ({first['rss_mb']:.0f} MB)"))
    loads.append(load())

    body = "\n".join(
        [
            "## Simulator (`python benchmarks/env_speed.py`)",
            "",
            f"Machine: {machine()}; 1-minute load average {' / '.join(loads)} over the run "
            "(the machine is shared: absolute times vary with it, ratios much less).",
            "",
            "| measure | value |",
            "|---|---|",
            *[f"| {k} | {v} |" for k, v in rows],
        ]
    )
    print(body)
    if not args.no_write:
        write_section("env", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
