"""Accuracy of the offline VLM under image variation, on the 50 published episodes.

    python benchmarks/vlm_robustness.py --frames /tmp/vr-frames   # writes docs/vlm.md's section
    python benchmarks/vlm_robustness.py --no-write --factors clean,warm,env_fog,varied
    python benchmarks/vlm_robustness.py --suite town01-easy  # another town: its own section
    # before / after: the same cached frames through an older checkout's responder
    python benchmarks/vlm_robustness.py --checkout ../old --frames /tmp/vr-frames \\
        --json before.json --label 4a7c4ab --no-write
    python benchmarks/vlm_robustness.py --frames /tmp/vr-frames --baseline before.json
    python benchmarks/vlm_robustness.py --env fog:appearance.fog=0.3   # any env option

Each episode's start: the drone's first downward frame at 60 m over the UGV (the env's
own render, reset seed 0). A *factor* changes what the camera delivers: an image
function (brightness, white balance, noise, blur, JPEG, haze, a cast shadow; seeded per
episode) and/or env options (``--env NAME:KEY=VALUE;KEY=VALUE``, e.g. an appearance
setting of the env: the frame is rendered again with them). Per factor:

- ``locate``: the default protocol's 3D-SPF prompt (target named by its colour, no
  instruction), greedy (temperature 0); a hit is the answered pixel cast to the ground
  with the camera's exact geometry within 5 m of the target (the success radius);
- ``plan_path``: AGC-VLN's first map (full annotation drawn on the frame, CAR/GOAL
  pixels in the prompt, GOAL at the episode's goal), the waypoints inverted as the UGV
  does; valid when the attribution's check passes (no building, tree or border crossed,
  at most 25 % of the length off the driving lanes), for each planner
  (``offline.planner=exact`` and ``patch``).

Ground truth (target position, town surfaces) is read only here, to score; the
responder sees the image and the prompt. Clean accuracy is the reference: the target is
at least 85 % of it under every factor.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np


def _checkout() -> str:
    """The checkout whose agc_agents / agc_env are measured (``--checkout``, else this one)."""
    if "--checkout" in sys.argv[:-1]:
        return str(Path(sys.argv[sys.argv.index("--checkout") + 1]).resolve())
    return str(Path(__file__).resolve().parents[1])


sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, _checkout())
from perf_doc import machine, write_section  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "vlm.md"
ImageFn = Callable[[np.ndarray, np.random.Generator], np.ndarray]


# -- factors ------------------------------------------------------------------------------
def _u8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.round(x), 0, 255).astype(np.uint8)


def brightness(gain: float) -> ImageFn:
    """Exposure: every channel times ``gain``."""
    return lambda img, rng: _u8(img.astype(np.float32) * gain)


def white_balance(r: float, b: float) -> ImageFn:
    """Colour temperature: red times ``r``, blue times ``b`` (warm: r > 1 > b)."""
    gains = np.array([r, 1.0, b], np.float32)
    return lambda img, rng: _u8(img.astype(np.float32) * gains)


def gaussian_noise(sigma: float) -> ImageFn:
    """Sensor noise: i.i.d. Gaussian per pixel and channel."""
    return lambda img, rng: _u8(img.astype(np.float32) + rng.normal(0.0, sigma, img.shape))


def blur(sigma_px: float) -> ImageFn:
    """Defocus / vibration: a Gaussian blur of ``sigma_px`` pixels."""
    return lambda img, rng: cv2.GaussianBlur(img, (0, 0), sigma_px)


def jpeg(quality: int) -> ImageFn:
    """Compression: a JPEG round trip at ``quality``."""

    def fn(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        ok, buf = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
        return cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1].copy()

    return fn


def haze(amount: float, airlight=(205, 210, 215)) -> ImageFn:
    """Contrast loss: ``(1 - amount) * image + amount * airlight`` (haze, glare)."""
    air = np.asarray(airlight, np.float32)
    return lambda img, rng: _u8(img.astype(np.float32) * (1.0 - amount) + air * amount)


def cast_shadow(darken: float = 0.5, tint=(0.92, 0.97, 1.06)) -> ImageFn:
    """A shadow (building or cloud) over a random half-plane covering 25-60 % of the
    frame: lit by the sky only, darker and bluer, with a soft edge."""
    tint_a = np.asarray(tint, np.float32) * darken

    def fn(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        h, w = img.shape[:2]
        angle = rng.uniform(0, 2 * math.pi)
        n = np.array([math.cos(angle), math.sin(angle)])
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        proj = (xx - w / 2) * n[0] + (yy - h / 2) * n[1]
        cut = np.quantile(proj, 1.0 - rng.uniform(0.25, 0.6))
        edge = 0.01 * w
        m = np.clip((proj - cut) / edge + 0.5, 0.0, 1.0)[..., None]
        f = img.astype(np.float32)
        return _u8(f * (1.0 - m) + f * tint_a * m)

    return fn


@dataclass(frozen=True)
class Factor:
    """One condition: an image function (seeded per episode) and/or env options."""

    name: str
    description: str
    image: ImageFn | None = None
    env_options: dict = field(default_factory=dict)
    seeded: bool = False
    """Render with reset seed = episode index (else 0, the clean frames' seed: the same
    traffic and parked cars as ``clean``, only the factor differs)."""


BASE_LOOK = {"appearance": "fixed"}
"""The look the image factors change: the env's ``fixed`` appearance (its first release's
look); a factor's env options replace it (``varied``: the env's seeded appearance)."""

FACTORS: dict[str, Factor] = {
    f.name: f
    for f in (
        Factor("clean", "the env's frame as rendered"),
        Factor("dark", "brightness x0.7", brightness(0.7)),
        Factor("bright", "brightness x1.3", brightness(1.3)),
        Factor("warm", "white balance R x1.08, B x0.92", white_balance(1.08, 0.92)),
        Factor("cool", "white balance R x0.92, B x1.08", white_balance(0.92, 1.08)),
        Factor("noise", "Gaussian noise sigma 20", gaussian_noise(20.0)),
        Factor("blur", "Gaussian blur sigma 1.5 px", blur(1.5)),
        Factor("jpeg", "JPEG quality 30", jpeg(30)),
        Factor("haze", "contrast loss 35 % toward a light grey", haze(0.35)),
        Factor("shadow", "a cast shadow (x0.5, bluer) over 25-60 % of the frame", cast_shadow()),
    )
}
"""The image-space factors at their default strengths (the issue's for brightness,
white balance and noise)."""

MIX = ("dark", "bright", "warm", "cool", "noise", "blur", "jpeg", "haze", "shadow")


def mix_factor(p: float = 0.3) -> Factor:
    """Each image factor of :data:`MIX` applied with probability ``p`` (exposure and
    white balance at most one each), in camera order, drawn per episode."""

    def fn(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        chosen = [n for n in MIX if rng.random() < p]
        for a, b in (("dark", "bright"), ("warm", "cool")):
            if a in chosen and b in chosen:
                chosen.remove(b if rng.random() < 0.5 else a)
        order = ("shadow", "haze", "dark", "bright", "warm", "cool", "blur", "noise", "jpeg")
        for n in order:
            if n in chosen:
                img = FACTORS[n].image(img, rng)
        return img

    return Factor("mix", f"each of the above with probability {p}", fn)


FACTORS["mix"] = mix_factor()


def appearance_factors() -> dict[str, Factor]:
    """Each factor group of the env's appearance alone at its typical strength
    (``agc_env.sensors.appearance.STRENGTH``, what ``agc-vln ablate appearance`` switches
    on) on the fixed look, rendered by the env (named ``env_<group>``)."""
    from agc_env.sensors.appearance import FACTOR_GROUPS, STRENGTH

    out = {}
    for group, names in FACTOR_GROUPS.items():
        opts = {f"appearance.{n}": STRENGTH[n] for n in names}
        desc = "env " + ", ".join(f"{n}={STRENGTH[n]}" for n in names)
        out[f"env_{group}"] = Factor(f"env_{group}", desc, None, opts)
    return out


FACTORS.update(appearance_factors())
FACTORS["fixed_seeded"] = Factor(
    "fixed_seeded",
    "the fixed look with reset seed = episode index (the traffic and parked cars of `varied`)",
    seeded=True,
)
FACTORS["varied"] = Factor(
    "varied",
    "the env's seeded appearance (`appearance=varied`: light, weather, sensor; reset seed ="
    " episode index)",
    None,
    {"appearance": "varied"},
    seeded=True,
)


def _options(spec: str) -> dict:
    """``KEY=VALUE;KEY=VALUE`` -> a dict, each value read as JSON where it parses."""
    opts = {}
    for item in filter(None, spec.split(";")):
        k, _, v = item.partition("=")
        try:
            opts[k.strip()] = json.loads(v)
        except json.JSONDecodeError:
            opts[k.strip()] = v
    return opts


def env_factor(spec: str) -> Factor:
    """``NAME:KEY=VALUE;KEY=VALUE`` -> a factor that renders with those env options. With
    ``appearance=varied`` it is seeded like ``varied`` (each episode its own draw), so that
    ``--env "dry:appearance=varied;appearance.rain=0"`` is the mix with one factor held."""
    name, _, rest = spec.partition(":")
    opts = _options(rest)
    if not name or not opts:
        raise ValueError(f"--env wants NAME:KEY=VALUE[;KEY=VALUE], got {spec!r}")
    desc = "env " + ", ".join(f"{k}={v}" for k, v in opts.items())
    return Factor(name, desc, None, opts, seeded=opts.get("appearance") == "varied")


# -- episodes -----------------------------------------------------------------------------
@dataclass
class Start:
    """One episode's start: frame, camera pose, and the ground truth that scores it.

    ``target_roof`` is the target's roof outline (4, 3: world x, y, z); ``others`` the
    ground positions (K, 2) of every other vehicle drawn (parked, distractors, the UGV,
    traffic), to tell what a wrong answer picked."""

    index: int
    image: np.ndarray
    pose: tuple[float, float, float, float]
    target_xy: tuple[float, float]
    target_name: str | None
    car_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    fov_deg: float
    sim: object
    target_roof: np.ndarray
    others: np.ndarray


def _frames_file(frames_dir: str, meta: dict) -> Path:
    import hashlib

    key = hashlib.sha1(json.dumps(meta, sort_keys=True).encode()).hexdigest()[:12]
    return Path(frames_dir) / f"starts-{key}.npz"


def starts(
    n: int,
    env_options: dict | None = None,
    suite: str = "town10hd",
    frames_dir: str | None = None,
    seeded: bool = False,
) -> list[Start]:
    """The first UAV frame of episodes ``0..n-1`` of ``suite``, reset with seed 0 (the
    release's frames) or, ``seeded``, with the episode index (each episode its own draw of
    what the options leave to the seed). ``frames_dir``: where the frames of each set of
    options are kept (written if missing; the frames are the env's, so the cache may
    serve runs of two checkouts of the responder)."""
    import agc_env

    env_options = {**BASE_LOOK, **(env_options or {})}
    meta = {"suite": suite, "env": env_options, "n": n, "seeded": seeded}
    cache = _frames_file(frames_dir, meta) if frames_dir else None
    env = agc_env.parallel_env(suite=suite, episodes=0, seed=0, config_overrides=env_options)
    if cache is not None and cache.exists():
        # each z[...] decompresses the whole array again: read every array once (a view
        # per episode of a fresh 185 MB image stack each time came to 9 GB for 50)
        with np.load(cache, allow_pickle=False) as z:
            data = {k: z[k] for k in ("images", "poses", "names", "truth", "roofs")}
            others = np.split(z["others"], np.cumsum(z["n_others"])[:-1])
        env.reset(seed=0, options={"episode": 0})
        sim = env.unwrapped.sim  # town and camera: the same for every episode
        out = []
        for i in range(n):
            g = data["truth"][i]
            out.append(
                Start(
                    i,
                    data["images"][i],
                    tuple(float(a) for a in data["poses"][i]),
                    (float(g[0]), float(g[1])),
                    str(data["names"][i]) or None,
                    (float(g[2]), float(g[3])),
                    (float(g[4]), float(g[5])),
                    float(g[6]),
                    sim,
                    data["roofs"][i],
                    others[i],
                )
            )
        return out
    out = []
    first = None  # one sim serves every Start (town and camera geometry): a sim is large
    for i in range(n):
        seed = i if seeded else 0
        if seeded and i and i % 10 == 0:  # each draw's rasters stay in the env's caches
            env.close()
            gc.collect()
            env = agc_env.parallel_env(
                suite=suite, episodes=0, seed=0, config_overrides=env_options
            )
        obs, infos = env.reset(seed=seed, options={"episode": i})
        sim = env.unwrapped.sim
        first = sim if first is None else first
        p = sim.position("uav")
        t = sim.scenario.target
        roof = np.column_stack([t.corners(), np.full(4, t.height)])
        others = [
            (v.x, v.y)
            for v in sim.dynamic_vehicles()
            if v.kind != "pedestrian" and math.dist((v.x, v.y), (t.x, t.y)) > 0.5
        ]
        out.append(
            Start(
                i,
                obs["uav"]["image"].copy(),
                (float(p[0]), float(p[1]), float(p[2]), float(sim.drone.yaw)),
                (float(t.x), float(t.y)),
                infos["uav"]["scenario"].get("target"),
                tuple(float(a) for a in sim.position("ugv")[:2]),
                tuple(float(a) for a in sim.goal[:2]),
                float(infos["uav"]["camera"]["fov_deg"]),
                first,
                roof,
                np.asarray(others, float).reshape(-1, 2),
            )
        )
    env.close()
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            cache,
            meta=json.dumps(meta),
            images=np.stack([s.image for s in out]),
            poses=np.array([s.pose for s in out]),
            names=np.array([s.target_name or "" for s in out]),
            truth=np.array([[*s.target_xy, *s.car_xy, *s.goal_xy, s.fov_deg] for s in out]),
            roofs=np.stack([s.target_roof for s in out]),
            others=np.concatenate([s.others for s in out]),
            n_others=np.array([len(s.others) for s in out]),
        )
    return out


_HEIGHTS: dict[int, object] = {}


def roof_visible(start: Start, steps: int = 80) -> float:
    """The share of the target's roof (its corners pulled 20 % in, and its centre) that
    the camera sees: rays from the camera that no building or tree crown rises above."""
    from agc_env.physics.drone import ObstacleHeights

    town = start.sim.town
    heights = _HEIGHTS.get(id(town))
    if heights is None:
        heights = _HEIGHTS[id(town)] = ObstacleHeights(town)
    roof = start.target_roof
    centre = roof.mean(axis=0)
    points = [centre, *(centre + 0.8 * (c - centre) for c in roof)]
    cam = np.asarray(start.pose[:3], float)
    seen = 0
    for p in points:
        ts = np.linspace(0.0, 1.0, steps)[1:-1]
        ray = cam[None, :] + ts[:, None] * (p - cam)[None, :]
        seen += all(heights.height_at(x, y) <= z + 0.05 for x, y, z in ray)
    return seen / len(points)


def locate_cause(start: Start, image: np.ndarray, prompt: str, point, cfg=None) -> str:
    """Why a locate answer missed: ``outside`` (the target is not in the frame),
    ``hidden`` (most of its roof is behind a building or a crown, :func:`roof_visible`), ``none``
    (no candidate: the image centre), else
    ``outranked`` (the target was among the candidates, another ranked first),
    ``colour`` (under 30 % of the target's roof in the asked colour's mask: the colour
    word did not match what the camera delivered) or ``shape`` (the roof is of the
    colour, but no candidate: shape, size or road tests rejected it, or it merged with a
    neighbour); with ``/vehicle`` when the answer is on another vehicle (within 3 m),
    ``/other`` when on none (a roof, paint, a shadow). Reads the responder's internals
    (diagnostic only: the answer itself came from the image and prompt)."""
    from agc_agents.vlm import offline
    from agc_agents.vlm.prompts import parse_prompt

    cfg = cfg or offline.OfflineConfig()
    colors = parse_prompt(prompt).colors
    cam, pose = start.sim.down_cam, start.pose
    roof = cam.world_to_pixel(pose, start.target_roof)
    h, w = image.shape[:2]
    if not np.all(np.isfinite(roof)) or not (
        np.any((roof[:, 0] >= 0) & (roof[:, 0] < w) & (roof[:, 1] >= 0) & (roof[:, 1] < h))
    ):
        return "outside"  # the target is out of the frame
    if roof_visible(start) < 0.5:
        return "hidden"
    cands = offline.find_vehicles(image, colors, cfg)
    if not cands:
        return "none"
    ground = cam.pixel_to_world(pose, np.array([[c.u, c.v] for c in cands]))
    found = bool(np.any(np.hypot(*(ground - np.asarray(start.target_xy)).T) <= 5.0))
    answer = cam.pixel_to_world(pose, np.asarray([point], float))[0]
    near = len(start.others) and np.min(np.hypot(*(start.others - answer).T)) <= 3.0
    picked = "/vehicle" if near else "/other"
    if found:
        return "outranked" + picked
    if not hasattr(offline, "locate_view") or not colors:
        return "missed" + picked
    view = offline.locate_view(image, cfg)
    poly = np.zeros(view.hsv.shape[:2], np.uint8)
    cv2.fillConvexPoly(poly, np.round(roof / view.scale).astype(np.int32), 1)
    inside = poly > 0
    share = max(
        float(offline.color_mask(view.hsv, c, view.rgb, view.light)[inside].mean()) for c in colors
    )
    return ("colour" if share < 0.3 else "shape") + picked


def plan_cause(check: dict | None) -> str:
    """Why a path is invalid: ``no reply``, else the first of ``building``, ``tree``,
    ``off map``, ``off road`` (more than 25 % of its length off the driving lanes)."""
    if check is None:
        return "no reply"
    for key, name in (("buildings", "building"), ("trees", "tree"), ("off_map", "off map")):
        if check[key]:
            return name
    return "off road"


def score(start: Start, image: np.ndarray, vlms: dict) -> dict:
    """Locate and plan on one (changed) frame; the scores, answers, failure causes and
    the responder's time per call."""
    from agc_agents.bench.attribution import check_path
    from agc_agents.geometry import pixel_to_ground
    from agc_agents.shared_map import MapBoard, MapPublisher
    from agc_agents.vlm import prompts

    size = (image.shape[1], image.shape[0])
    text = prompts.locate(None, size, target=start.target_name)
    ref = reference_s(3)  # the time unit, measured beside each call (load varies)
    locate = vlms["exact"].query("locate", text, [image])
    ground = start.sim.down_cam.pixel_to_world(start.pose, np.asarray([locate.parsed["point"]]))
    err = float(math.dist(ground[0][:2], start.target_xy))
    out = {"episode": start.index, "locate_error_m": err, "locate_hit": err <= 5.0}
    out["locate_s"], out["reference_s"] = locate.latency_s, ref
    if err > 5.0:
        out["locate_cause"] = locate_cause(start, image, text, locate.parsed["point"])
    shared = MapPublisher(MapBoard(), "full", "episode").publish(
        image, start.pose, start.fov_deg, 0.0, 0.0, start.car_xy, start.goal_xy, None
    )
    prompt = prompts.plan_path(size, "full", shared.car_px, shared.goal_px)
    for name, vlm in vlms.items():
        reply = vlm.query("plan_path", prompt, [shared.image])
        check = None
        if reply.ok:
            pts = np.asarray(reply.parsed["waypoints"], float)
            world = pixel_to_ground(pts, start.pose, size, start.fov_deg, "original")
            check = check_path(world, start.sim.town)
        out[f"plan_{name}"] = bool(check and check["valid"])
        out[f"plan_{name}_s"] = reply.latency_s
        if not out[f"plan_{name}"]:
            out[f"plan_{name}_cause"] = plan_cause(check)
    return out


def evaluate(
    factors: list[Factor],
    n: int = 50,
    planners=("exact", "patch"),
    seed: int = 0,
    frames_dir: str | None = None,
    checkpoint: str | None = None,
    suite: str = "town10hd",
    photometric: dict | None = None,
) -> dict[str, list[dict]]:
    """Per factor, per episode: the scores of :func:`score`. ``photometric``: fields of
    the responder's ``PhotometricConfig`` to change (an A/B of its estimator)."""
    from agc_agents.vlm import OfflineVLM
    from agc_agents.vlm.offline import OfflineConfig

    extra = {}
    if photometric:
        from agc_agents.vlm.photometric import PhotometricConfig

        extra["photometric"] = PhotometricConfig(**photometric)
    vlms = {}
    for p in planners:
        try:
            vlms[p] = OfflineVLM(OfflineConfig(planner=p, **extra), temperature=0.0)
        except TypeError:  # a responder without planner modes
            if extra:  # its estimator cannot be changed: say so rather than measure another
                msg = "--photometric: this checkout's OfflineConfig has no such fields"
                raise SystemExit(msg) from None
            vlms[p] = OfflineVLM(temperature=0.0)
    if "exact" not in vlms:
        vlms = {"exact": OfflineVLM(OfflineConfig(**extra), temperature=0.0), **vlms}
    cached: dict[str, list[Start]] = {}
    out: dict[str, list[dict]] = {}
    for f in factors:
        key = json.dumps([f.env_options, f.seeded], sort_keys=True)
        if key not in cached:
            # keep the clean frames (the image factors change them), no other set
            cached = {k: v for k, v in cached.items() if k == _CLEAN_KEY}
            cached[key] = starts(n, f.env_options, suite, frames_dir, f.seeded)
        t0 = time.perf_counter()
        rows = []
        for s in cached[key]:
            img = s.image
            if f.image is not None:
                rng = np.random.default_rng([seed, s.index, _crc(f.name)])
                img = f.image(img, rng)
            rows.append(score(s, img, vlms))
        out[f.name] = rows
        counts = ", ".join(
            f"{k} {sum(r[k] for r in rows)}"
            for k in rows[0]
            if k != "episode" and isinstance(rows[0][k], bool)
        )
        causes = ", ".join(f"{c} {k}" for c, k in _causes(rows, "locate_cause").items())
        print(
            f"{f.name}: {counts} ({time.perf_counter() - t0:.0f} s); locate misses: {causes}",
            file=sys.stderr,
        )
        if checkpoint:  # a run stopped later keeps the factors it measured
            Path(checkpoint).write_text(json.dumps({"label": "partial", "results": out}))
    return out


_CLEAN_KEY = json.dumps([{}, False], sort_keys=True)


def _causes(rows: list[dict], key: str) -> dict[str, int]:
    """Failure causes under ``key``, most frequent first."""
    counts: dict[str, int] = {}
    for r in rows:
        if key in r:
            counts[r[key]] = counts.get(r[key], 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: -kv[1]))


def _crc(name: str) -> int:
    import zlib

    return zlib.crc32(name.encode())


METRICS = (
    ("locate_hit", "locate"),
    ("plan_exact", "plan_path exact"),
    ("plan_patch", "plan_path patch"),
)
TARGET = 0.85


def _count(rows: list[dict], key: str) -> int:
    return sum(bool(r[key]) for r in rows)


def table(
    results: dict[str, list[dict]],
    factors: dict[str, Factor],
    baseline: dict[str, list[dict]] | None = None,
) -> list[str]:
    """Markdown rows: per factor, the count of each metric and its share of the clean
    count (in bold when under :data:`TARGET`); ``baseline`` (the same factors measured
    with another checkout) adds a "before" cell to each metric it has."""
    first = next(iter(results.values()))[0]
    metrics = [(k, label) for k, label in METRICS if k in first]
    head, rule = ["factor", "change"], ["---", "---"]
    for k, label in metrics:
        if baseline and k in next(iter(baseline.values()))[0]:
            head.append(f"{label} before")
            rule.append("---")
        head += [label, "of clean"]
        rule += ["---", "---"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(rule) + "|"]

    def share(res: dict[str, list[dict]], name: str, k: str) -> str:
        clean = res.get("clean")
        c = _count(clean, k) if clean else 0
        if not c or name not in res:
            return "—"
        r = _count(res[name], k) / c
        return f"**{100 * r:.0f} %**" if r < TARGET else f"{100 * r:.0f} %"

    for name, rows in results.items():
        cells = [name, factors[name].description if name in factors else ""]
        for k, _ in metrics:
            if baseline and k in next(iter(baseline.values()))[0]:
                b = baseline.get(name)
                cells.append(f"{_count(b, k)}/{len(b)} ({share(baseline, name, k)})" if b else "—")
            cells += [f"{_count(rows, k)}/{len(rows)}", share(results, name, k)]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def cause_table(
    results: dict[str, list[dict]], baseline: dict[str, list[dict]] | None = None
) -> list[str]:
    """Markdown rows: per factor, the locate misses and the exact planner's invalid paths
    by cause (:func:`locate_cause`, :func:`plan_cause`), before and after."""

    def cell(rows: list[dict] | None, key: str) -> str:
        if rows is None:
            return "—"
        return ", ".join(f"{c} {k}" for c, k in _causes(rows, key).items()) or "none"

    runs = [("", results)] + ([(" before", baseline)] if baseline else [])
    head = ["factor"]
    for label, _ in runs:
        head += [f"locate misses{label}", f"plan_path exact failures{label}"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
    for name in results:
        cells = [name]
        for _, res in runs:
            rows = res.get(name)
            cells += [cell(rows, "locate_cause"), cell(rows, "plan_exact_cause")]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def reference_s(repeats: int = 50) -> float:
    """The median time of one ``cv2.warpAffine`` of a 1280 x 960 RGB frame: the unit the
    responder's speed is given in (a ratio survives a loaded machine better than seconds)."""
    img = np.random.default_rng(0).integers(0, 255, (960, 1280, 3), np.uint8)
    m = np.array([[0.9, 0.1, 5.0], [-0.1, 0.9, 3.0]], np.float32)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        cv2.warpAffine(img, m, (1280, 960))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def speed(results: dict[str, list[dict]]) -> dict[str, float]:
    """Median seconds per call of locate and exact plan_path over every row, and the
    median of each call's time over the :func:`reference_s` measured beside it."""
    out = {}
    rows = [r for rs in results.values() for r in rs if "reference_s" in r]
    for key in ("locate_s", "plan_exact_s"):
        vals = [r[key] for r in rows if key in r]
        if vals:
            out[key] = float(np.median(vals))
            out[key + "_ratio"] = float(np.median([r[key] / r["reference_s"] for r in rows]))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--factors", default=",".join(FACTORS), help="comma-separated names")
    ap.add_argument("--env", action="append", default=[], metavar="NAME:KEY=VALUE;...")
    ap.add_argument("--n", type=int, default=50, help="episodes (default: all 50)")
    ap.add_argument("--suite", default="town10hd", help="the episodes' suite")
    ap.add_argument("--planners", default="exact,patch")
    ap.add_argument(
        "--photometric",
        default="",
        metavar="KEY=VALUE;...",
        help="change PhotometricConfig fields, e.g. 'reference_grey=[1,1,1]'",
    )
    ap.add_argument("--json", default=None, help="write the per-episode rows here")
    ap.add_argument("--frames", default=None, help="a directory caching the rendered frames")
    ap.add_argument(
        "--checkout", default=None, help="measure the responder of another checkout (a path)"
    )
    ap.add_argument(
        "--baseline", default=None, help="a --json file of another checkout: 'before' columns"
    )
    ap.add_argument("--label", default=None, help="what --json's results are of (a commit)")
    ap.add_argument(
        "--from-json", default=None, help="render the table of an earlier --json run (no run)"
    )
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    chosen = [FACTORS[n.strip()] for n in args.factors.split(",") if n.strip()]
    chosen += [env_factor(s) for s in args.env]
    known = {**FACTORS, **{f.name: f for f in chosen}}
    planners = tuple(p for p in args.planners.split(",") if p)
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
    else:
        load, t0 = os.getloadavg(), time.perf_counter()
        results = evaluate(
            chosen,
            args.n,
            planners,
            0,
            args.frames,
            args.json,
            args.suite,
            _options(args.photometric),
        )
        saved = {
            "label": args.label or _commit(),
            "command": "python benchmarks/vlm_robustness.py " + " ".join(argv or sys.argv[1:]),
            "suite": args.suite,
            "results": results,
            "wall_s": time.perf_counter() - t0,
            "load": [round(x, 1) for x in load],
            "load_end": [round(x, 1) for x in os.getloadavg()],
        }
        if args.json:
            Path(args.json).write_text(json.dumps(saved, indent=1))
    body = "\n".join(report(saved, known, args.baseline))
    print(body)
    if not args.no_write:
        write_section(section_name(args.suite), body, DOC)
    return 0


def section_name(suite: str) -> str:
    """The docs/vlm.md section of a suite's table: one per town, the published town's
    ``robustness``."""
    return "robustness" if suite == "town10hd" else f"robustness-{suite}"


def _commit() -> str:
    """The measured checkout's commit (with ``+`` when its tree has changes)."""
    import subprocess

    def git(*a: str) -> str:
        return subprocess.run(
            ["git", "-C", _checkout(), *a], capture_output=True, text=True
        ).stdout.strip()

    head = git("rev-parse", "--short", "HEAD") or "unknown"
    return head + ("+" if git("status", "--porcelain", "--untracked-files=no") else "")


def report(saved: dict, known: dict[str, Factor], baseline_path: str | None = None) -> list[str]:
    """The section of docs/vlm.md for one run (and its ``--baseline`` run)."""
    results = saved["results"]
    n = len(next(iter(results.values())))
    suite = saved.get("suite", "town10hd")
    baseline, before, base = None, "", {}
    if baseline_path:
        base = json.loads(Path(baseline_path).read_text())
        baseline = base.get("results", base)
        before = (
            f" *before*: the same frames and scoring through the responder of "
            f"{base.get('label', 'a baseline')} (`--checkout`, `--baseline`)."
        )
    lines = [
        f"## Robustness of the offline responder (image variation, {suite})",
        "",
        f"The {n} published `{suite}` episodes, the drone's first frame at 60 m, rendered "
        "by the env in its `fixed` look; each factor changes the frame as a camera would "
        "deliver it: an image function seeded per episode (`dark` ... `mix`), or the env's "
        "own appearance, rendered (`env_<factor>`: one factor group at its typical "
        "strength `STRENGTH` on the fixed look, reset seed 0 as `clean`; `varied`: the "
        "default seeded mix, reset seed = episode index). *locate*: the default 3D-SPF "
        "prompt (target named by "
        "colour, no instruction), greedy; a hit is within 5 m of the target (pixel cast "
        "with the exact camera geometry). *plan_path*: AGC-VLN's first map, the path valid "
        "under the failure attribution's check, per planner (`offline.planner`). *of "
        f"clean*: the share of the clean count (target: at least {100 * TARGET:.0f} %; in "
        "bold where missed)." + before,
        "",
        *table(results, known, baseline),
        "",
        "Failure causes (`locate_cause`, `plan_cause` in the script): *none* no candidate; "
        "*outranked* the target was a candidate and another ranked first; *colour* under "
        "30 % of the target's roof in the asked colour's mask; *shape* the roof has the "
        "colour but no candidate was kept there; */vehicle* the answer is on another "
        "vehicle, */other* on none.",
        "",
        *cause_table(results, baseline),
        "",
    ]
    for label, run in (("this run", saved), ("before", base)):
        if not run.get("results"):
            continue
        sp = speed(run["results"])
        lines.append(
            f"- {label}: `{run.get('command', 'python benchmarks/vlm_robustness.py')}` on "
            f"commit {run.get('label', '?')}, {run.get('wall_s', 0):.0f} s on {machine()}, "
            f"load average {run.get('load', '?')} at the start, {run.get('load_end', '?')} "
            f"at the end; median per call: locate {1e3 * sp.get('locate_s', 0):.1f} ms "
            f"({sp.get('locate_s_ratio', 0):.1f} x one 1280 x 960 `cv2.warpAffine`), "
            f"plan_path exact {1e3 * sp.get('plan_exact_s', 0):.1f} ms "
            f"({sp.get('plan_exact_s_ratio', 0):.1f} x)."
        )
    return lines


if __name__ == "__main__":
    raise SystemExit(main())
