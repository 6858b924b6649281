"""The cost of the appearance (light, weather, sensor effects), for ``env_speed.py``.

Each effect is timed on a copy of a clean Town10HD frame against one cv2.warpAffine of
the same output size (the ratio of ``env_speed.py``, processor time, cv2 on one
thread); a new lighting by the first frames drawn in it against frames in a lighting
already composited; the env by steps per second with both cameras every step, the
``fixed`` look against weather on.

    python benchmarks/appearance_cost.py   # writes the "appearance" section of docs/performance.md
    python benchmarks/appearance_cost.py --varied --baseline /path/to/other/checkout
        # what a `varied` frame's effects cost, per effect, this checkout against another
        # (the "appearance-varied" section)

``python benchmarks/env_speed.py`` runs it too.
"""

from __future__ import annotations

import collections
import json
import os
import time
from pathlib import Path

import cv2
import numpy as np

import agc_env
from agc_env.config import AppearanceConfig
from agc_env.seeding import stream
from agc_env.sensors.appearance import FACTOR_GROUPS, STRENGTH, draw
from agc_env.sensors.effects import FrameContext
from agc_env.sensors.lighting import Lighting

EVERY_STEP = {"uav_camera.rate_hz": 20, "ugv_camera.rate_hz": 20}
STEPS = 60  # env steps per figure
VARIED_SEEDS = 40  # draws of `varied` a frame's effects are averaged over


def _effect_cases(sim) -> dict[str, tuple]:
    """name -> (camera, effects, clean frame, context)."""
    out = {}
    for cam, agent in ((sim.down_cam, "uav"), (sim.fwd_cam, "ugv")):
        clean = sim.render_camera(agent)
        pose = (*sim.drone.position, 0.0) if agent == "uav" else tuple(sim.car.pose)
        ctx = FrameContext(cam.kind, pose, cam.f, np.random.default_rng(0), 10.0, (5, 2, 0, 0.3))
        size = f"{cam.width}x{cam.height}"
        for factor, fields in FACTOR_GROUPS.items():
            if factor in ("sun", "paint"):  # light and paint: no image-space pass
                continue
            cond = draw(
                AppearanceConfig("fixed", **{k: STRENGTH[k] for k in fields}), stream(0, "a")
            )
            effects = cond.effects(cam.kind)
            if effects:
                out[f"{cam.kind} {size}: {factor}"] = (cam, effects, clean, ctx)
        every = AppearanceConfig("fixed", **{k: STRENGTH[k] for k in STRENGTH if k != "paint"})
        out[f"{cam.kind} {size}: every factor at once"] = (
            cam,
            draw(every, stream(0, "a")).effects(cam.kind),
            clean,
            ctx,
        )
    return out


def effect_rows(pairs: int = 15) -> list[tuple[str, str]]:
    """Rows (measure, value) of the appearance's costs."""
    from env_speed import ratio, reference_warp, steps_per_second

    env = agc_env.parallel_env(appearance="fixed")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    rows = []
    for name, (cam, effects, clean, ctx) in _effect_cases(sim).items():
        buf = np.empty_like(clean)

        def frame(effects=effects, clean=clean, ctx=ctx, buf=buf):
            np.copyto(buf, clean)
            img = buf
            for e in effects:
                img = e(img, ctx)

        r, f_ms, w_ms = ratio(frame, reference_warp(sim.raster, cam.width, cam.height, 1.0), pairs)
        rows.append((f"effect {name} / warpAffine", f"**{r:.2f}** ({f_ms:.1f} / {w_ms:.1f} ms)"))
        print(*rows[-1], sep=": ", flush=True)

    # a new lighting: the first frames in it recast the static shadows under the views
    x, y, z = sim.drone.position
    vehicles = [*sim.static_vehicles, sim.ugv_vehicle()]
    down, fwd = sim.down_cam, sim.fwd_cam
    warp = reference_warp(sim.raster, down.width, down.height, 1.0)
    w = min(_cpu(warp) for _ in range(10))
    new, old = [], []
    for k in range(4):
        light = Lighting.from_sun(20.0 + 77.0 * k, 25.0 + 9.0 * k, 0.52, 0.45)
        for cam in (down, fwd):
            cam.lighting = light
        new.append(
            _cpu(lambda k=k: down.render(sim.raster, sim.town, vehicles, (x + k, y, z, 0.0)))
            + _cpu(lambda k=k: fwd.render(sim.raster, sim.town, [], (*sim.car.pose[:2], k)))
        )
        old.append(
            _cpu(lambda k=k: down.render(sim.raster, sim.town, vehicles, (x + k + 1, y, z, 0.0)))
            + _cpu(lambda k=k: fwd.render(sim.raster, sim.town, [], (*sim.car.pose[:2], k + 0.5)))
        )
    extra = (np.median(new) - np.median(old)) / w
    rows.append(
        (
            "a new lighting (new episode): its first downward + forward frame, beyond two"
            " frames in a lighting already composited, in warpAffines of 1280x960",
            f"**{extra:.0f}** ({1e3 * (np.median(new) - np.median(old)):.0f} ms)",
        )
    )

    # the env: processor time per step with both cameras every step, against `fixed`
    # (wall-clock steps/s mean little on a shared machine; a ratio in one run does)
    base = None
    for label, cfg in (
        ("`fixed`", AppearanceConfig("fixed")),
        ("`varied` (the draw of seed 0)", AppearanceConfig()),
        ("weather only (overcast 0.5, fog 0.35, rain 0.8)", _weather_only()),
        ("every factor on", AppearanceConfig("fixed", **STRENGTH)),
    ):
        env = agc_env.parallel_env(config_overrides={**EVERY_STEP, "appearance": cfg})
        cost = 1.0 / steps_per_second(env, STEPS)  # processor s per step
        base = base or cost
        rows.append(
            (
                f"env step, both cameras every step, {label}: processor time / `fixed`'s",
                f"**{cost / base:.2f}** ({1e3 * cost:.0f} ms a step)",
            )
        )
    return rows


def _varied_frames(seeds: int):
    """Per camera: (camera, a clean Town10HD frame, its pose, a warpAffine of its output
    size, the effect chains of the ``varied`` draws of seeds ``0..seeds-1``)."""
    from env_speed import reference_warp

    env = agc_env.parallel_env(appearance="fixed")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    for cam, agent in ((sim.down_cam, "uav"), (sim.fwd_cam, "ugv")):
        clean = sim.render_camera(agent)
        pose = (*sim.drone.position, 0.0) if agent == "uav" else tuple(sim.car.pose)
        warp = reference_warp(sim.raster, cam.width, cam.height, 1.0)
        chains = [
            draw(AppearanceConfig(), stream(s, "appearance")).effects(cam.kind)
            for s in range(seeds)
        ]
        yield cam, clean, pose, warp, chains


def varied_profile(seeds: int = VARIED_SEEDS, rounds: int = 2) -> dict[str, dict[str, float]]:
    """What the effects of a ``varied`` frame cost, per camera and effect: each
    effect's processor time per frame, averaged over the draws of seeds
    ``0..seeds-1`` (an effect a draw does not have costs that draw nothing), in
    cv2.warpAffines of the camera's output size (one before each frame, their median).
    Each draw's chain runs on a copy of the same clean Town10HD frame, its generator
    seeded by the draw's seed; ``rounds`` passes over the draws after one to warm up.
    Returns camera label -> effect name -> warpAffines, with ``"all"`` their sum."""
    clock = time.process_time
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    out = {}
    try:
        for cam, clean, pose, warp, chains in _varied_frames(seeds):
            buf = np.empty_like(clean)
            cost: dict[str, float] = collections.defaultdict(float)
            warps = []
            for r in range(rounds + 1):
                for s, chain in enumerate(chains):
                    c0 = clock()
                    warp()
                    warps.append(clock() - c0)
                    np.copyto(buf, clean)
                    img = buf
                    rng = np.random.default_rng(s)
                    ctx = FrameContext(cam.kind, pose, cam.f, rng, 10.0, (5, 2, 0, 0.3))
                    for effect in chain:
                        c0 = clock()
                        img = effect(img, ctx)
                        if r:
                            cost[type(effect).__name__] += clock() - c0
            w = float(np.median(warps[seeds:]))
            per = {k: v / (rounds * seeds) / w for k, v in cost.items()}
            out[f"{cam.kind} {cam.width}x{cam.height}"] = {**per, "all": sum(per.values())}
    finally:
        cv2.setNumThreads(threads)
    return out


def chain_comparison(baseline: str, seeds: int = 30, rounds: int = 2) -> str:
    """The effects of ``varied`` frames in one process, this checkout's against the same
    effects from ``baseline``'s modules (``grading``, ``lens``, ``weather`` loaded from
    that checkout; the chains are the same draws, their classes swapped): per draw, the
    two chains one after the other on copies of the same clean Town10HD frame (which
    goes first alternates), the fastest of ``rounds``; a warpAffine of the output size
    before each draw. The section's body."""
    import dataclasses
    import importlib.util
    import sys

    from env_speed import load
    from perf_doc import machine

    def module(name):
        path = Path(baseline) / "agc_env" / "sensors" / f"{name}.py"
        spec = importlib.util.spec_from_file_location(f"baseline_{name}", path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
        return mod

    old = {name: module(name) for name in ("grading", "lens", "weather")}

    def swapped(effect):
        cls = getattr(old[type(effect).__module__.rsplit(".", 1)[-1]], type(effect).__name__)
        fields = dataclasses.fields(effect)
        return cls(**{f.name: getattr(effect, f.name) for f in fields if f.init and f.repr})

    loads = [load()]
    clock = time.process_time
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    rows = []
    try:
        for cam, clean, pose, warp, new in _varied_frames(seeds):
            chains = {"baseline": [[swapped(e) for e in c] for c in new], "this": new}
            buf = np.empty_like(clean)
            cost: dict = {k: collections.defaultdict(list) for k in chains}
            warps = []
            for r in range(rounds + 1):
                for s in range(seeds):
                    c0 = clock()
                    warp()
                    warps.append(clock() - c0)
                    for k in ("baseline", "this") if s % 2 else ("this", "baseline"):
                        np.copyto(buf, clean)
                        img = buf
                        rng = np.random.default_rng(s)
                        ctx = FrameContext(cam.kind, pose, cam.f, rng, 10.0, (5, 2, 0, 0.3))
                        c0 = clock()
                        for effect in chains[k][s]:
                            img = effect(img, ctx)
                        if r:
                            cost[k][s].append(clock() - c0)
            w = float(np.median(warps))
            mean = {k: np.mean([min(v) for v in cost[k].values()]) / w for k in chains}
            rows.append(
                f"| {cam.kind} {cam.width}x{cam.height} | {mean['baseline']:.2f} |"
                f" {mean['this']:.2f} | {mean['this'] / mean['baseline']:.2f} |"
            )
    finally:
        cv2.setNumThreads(threads)
    loads.append(load())
    here = str(Path(__file__).resolve().parents[1])
    return "\n".join(
        [
            "## A `varied` frame's effects, this checkout against another, in one process"
            " (`python benchmarks/appearance_cost.py --chains --baseline CHECKOUT`)",
            "",
            f"Machine: {machine()}; 1-minute load average {' / '.join(loads)}. The effect"
            f" chains of the `varied` draws of seeds 0-{seeds - 1}, each draw's two chains"
            " one after the other on copies of the same clean Town10HD frame (the effect"
            " modules of the baseline loaded from its checkout), the fastest of"
            f" {rounds} rounds, their mean over the draws, in cv2.warpAffines of the output"
            f" size. Baseline `{baseline}` at {_head(baseline)}; this checkout at"
            f" {_head(here)}.",
            "",
            "| camera | baseline | this checkout | after / before |",
            "|---|---|---|---|",
            *rows,
        ]
    )


def step_ratios(rounds: int = 3) -> dict[str, float]:
    """Processor time of an env step with both cameras every step, ``varied`` (seed 0's
    draw) and weather only against ``fixed``: the three envs in turn, ``rounds`` times,
    each the median of its rounds."""
    from env_speed import steps_per_second

    configs = {
        "fixed": AppearanceConfig("fixed"),
        "varied": AppearanceConfig(),
        "weather only": _weather_only(),
    }
    envs = {
        k: agc_env.parallel_env(config_overrides={**EVERY_STEP, "appearance": cfg})
        for k, cfg in configs.items()
    }
    costs: dict[str, list[float]] = {k: [] for k in envs}
    for _ in range(rounds):
        for k, env in envs.items():
            costs[k].append(1.0 / steps_per_second(env, STEPS))
    med = {k: float(np.median(v)) for k, v in costs.items()}
    return {
        "varied / fixed": med["varied"] / med["fixed"],
        "weather only / fixed": med["weather only"] / med["fixed"],
        "fixed, ms a step": 1e3 * med["fixed"],
    }


def compare_varied(baseline: str, rounds: int = 2) -> str:
    """:func:`varied_profile` of this checkout and of ``baseline`` (a checkout's root),
    each in fresh processes, alternating (``rounds`` of each); the section's body."""
    import subprocess
    import sys

    from env_speed import load
    from perf_doc import machine

    here = str(Path(__file__).resolve().parents[1])
    runs: dict[str, list] = {"baseline": [], "this checkout": []}
    loads = [load()]
    for _ in range(rounds):
        for label, root in (("baseline", baseline), ("this checkout", here)):
            proc = subprocess.run(
                [sys.executable, __file__, "--profile-json"],
                capture_output=True,
                text=True,
                check=True,
                env={**os.environ, "PYTHONPATH": root},
            )
            runs[label].append(json.loads(proc.stdout.strip().splitlines()[-1]))
            loads.append(load())
            print(label, runs[label][-1], flush=True)
    rows = []
    for cam in runs["baseline"][0]:
        if cam == "env step":
            continue
        names = sorted(
            {n for r in runs["baseline"] + runs["this checkout"] for n in r[cam]},
            key=lambda n: (n == "all", -max(r[cam].get(n, 0) for r in runs["baseline"])),
        )
        for name in names:
            before = np.mean([r[cam].get(name, 0.0) for r in runs["baseline"]])
            after = np.mean([r[cam].get(name, 0.0) for r in runs["this checkout"]])
            label = "**every effect of the frame**" if name == "all" else name
            rows.append(f"| {cam} | {label} | {before:.2f} | {after:.2f} | {after / before:.2f} |")
    steps = []
    for name in runs["baseline"][0]["env step"]:
        before = np.mean([r["env step"][name] for r in runs["baseline"]])
        after = np.mean([r["env step"][name] for r in runs["this checkout"]])
        steps.append(f"| {name} | {before:.2f} | {after:.2f} |")
    return "\n".join(
        [
            "## A `varied` frame's effects, before and after"
            " (`python benchmarks/appearance_cost.py --varied --baseline CHECKOUT`)",
            "",
            f"Machine: {machine()}; 1-minute load average {' / '.join(loads)} over the run."
            f" Each effect's processor time per frame, averaged over the `varied` draws of"
            f" seeds 0-{VARIED_SEEDS - 1} (an effect a draw lacks counts 0), in"
            " cv2.warpAffines of the camera's output size; each checkout in"
            f" {rounds} fresh processes, alternating, their mean. Baseline: `{baseline}`"
            f" at {_head(baseline)}; this checkout at {_head(here)}.",
            "",
            "| camera | effect | baseline | this checkout | after / before |",
            "|---|---|---|---|---|",
            *rows,
            "",
            "An env step with both cameras every step (Town10HD episode 0, moderate"
            " traffic, the drone flying and turning, the car driving), processor time in"
            f" the same processes: the three looks in turn, {STEPS} steps each, three"
            " times, each the median (weather only: overcast 0.5, fog 0.35, rain 0.8;"
            " issue 11's target for it is 1.2).",
            "",
            "| env step | baseline | this checkout |",
            "|---|---|---|",
            *steps,
        ]
    )


def _head(root: str) -> str:
    import subprocess

    out = subprocess.run(
        ["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    )
    return out.stdout.strip() or "?"


def _weather_only() -> AppearanceConfig:
    return AppearanceConfig("fixed", overcast=0.5, fog=0.35, rain=0.8)


def _cpu(fn) -> float:
    t = time.process_time()
    fn()
    return time.process_time() - t


def write(pairs: int = 15, write_doc: bool = True) -> str:
    """Measure, print and (``write_doc``) write the section; returns its body."""
    from env_speed import load
    from perf_doc import machine, write_section

    loads = [load()]
    rows = effect_rows(pairs)
    loads.append(load())
    body = "\n".join(
        [
            "## Appearance: light, weather and sensor effects"
            " (`python benchmarks/appearance_cost.py`)",
            "",
            f"Machine: {machine()}; 1-minute load average {' / '.join(loads)} over the run."
            " Each effect on a copy of a clean Town10HD frame against one cv2.warpAffine of"
            " the same output size (processor time, one thread, fastest of the runs); each"
            " factor at the strength `agc-vln ablate appearance` uses. A new lighting is"
            " composited lazily, tile by tile, where the cameras look (see"
            " `docs/rendering.md`).",
            "",
            "| measure | value |",
            "|---|---|",
            *[f"| {k} | {v} |" for k, v in rows],
        ]
    )
    print(body)
    if write_doc:
        write_section("appearance", body)
    return body


if __name__ == "__main__":
    import argparse
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=15)
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--varied", action="store_true", help="a varied frame's effects, per effect")
    ap.add_argument("--baseline", default=None, help="with --varied: the checkout to compare")
    ap.add_argument("--chains", action="store_true", help="varied chains against --baseline's")
    ap.add_argument("--profile-json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.chains:
        body = chain_comparison(args.baseline or str(Path(__file__).resolve().parents[1]))
        print(body)
        if not args.no_write:
            from perf_doc import write_section

            write_section("appearance-chains", body)
    elif args.profile_json:
        print(json.dumps({**varied_profile(), "env step": step_ratios()}))
    elif args.varied:
        body = compare_varied(args.baseline or str(Path(__file__).resolve().parents[1]))
        print(body)
        if not args.no_write:
            from perf_doc import write_section

            write_section("appearance-varied", body)
    else:
        write(args.pairs, not args.no_write)
