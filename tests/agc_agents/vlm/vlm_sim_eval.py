"""Accuracy of the offline responder on simulator renders (Town10HD).

The responder sees only the image and the prompt; this harness uses the simulator for
ground truth: scenes come from the scenario code's own target and distractor placement,
pixels are cast to the ground with the exact camera geometry, and paths are checked
against ``Town.on_surface``. ``PYTHONPATH=. python tests/agc_agents/vlm/vlm_sim_eval.py``
prints the figures in docs/vlm.md (``--n`` scenes per altitude).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from agc_agents.shared_map import annotate
from agc_agents.vlm import OfflineVLM, prompts
from agc_env.config import DownwardCameraConfig
from agc_env.scenario import dress_scene, lane_heading_at, make_target, write_instruction
from agc_env.sensors.downward import DownwardCamera
from agc_env.sensors.raster import TownRaster
from agc_env.town import load_town

ALTITUDES = (30.0, 60.0, 90.0, 120.0)


@dataclass
class World:
    town: object
    raster: TownRaster
    camera: DownwardCamera
    lanes: list  # (x, y) points on non-junction driving lanes


def world(name: str = "town10hd") -> World:
    town = load_town(name)
    pts = []
    for cl in town.centerlines:
        if cl.junction:
            continue
        p = np.asarray(cl.points)
        if len(p) >= 2:
            pts.extend(p[:: max(1, len(p) // 6)].tolist())
    return World(town, TownRaster.for_town(town, 0.1), DownwardCamera(DownwardCameraConfig()), pts)


def scene(w: World, rng: np.random.Generator, same_color: bool):
    """A target truck on a lane with distractors (one same-coloured if ``same_color``)."""
    for _ in range(100):
        x, y = w.lanes[int(rng.integers(len(w.lanes)))]
        if w.town.is_drivable(x, y):
            break
    heading, _ = lane_heading_at(w.town, x, y)
    target, kind = make_target(rng, (x, y), heading)
    distractors = dress_scene(w.town, rng, target, [], same_color_prob=1.0 if same_color else 0.0)
    if not same_color:
        distractors = [
            d for d in distractors if not (d.kind == "truck" and d.color_name == target.color_name)
        ]
    instruction = write_instruction(w.town, target, kind, rng)
    return target, distractors, instruction


def locate_trial(
    w: World, vlm: OfflineVLM, rng, altitude: float, same_color: bool, with_instruction: bool = True
) -> dict:
    """One locate query; the ground error of the answered point (cast at z = 0)."""
    target, distractors, instruction = scene(w, rng, same_color)
    yaw = float(rng.uniform(-math.pi, math.pi))
    half = altitude * math.tan(math.radians(54.0)) * 0.6  # keep the target well in view
    off = rng.uniform(-1, 1, 2) * np.array([half, half * 0.75])
    pose = (target.x + off[0], target.y + off[1], altitude, yaw)
    img = w.camera.render(w.raster, w.town, [target, *distractors], pose)
    p = prompts.locate(instruction if with_instruction else None, (img.shape[1], img.shape[0]))
    r = vlm.query("locate", p, [img])
    ground = w.camera.pixel_to_world(pose, np.asarray([r.parsed["point"]]))[0]
    err = float(math.hypot(ground[0] - target.x, ground[1] - target.y))
    same = sum(d.kind == "truck" and d.color_name == target.color_name for d in distractors)
    return {
        "altitude": altitude,
        "error_m": err,
        "height": r.parsed["height"],
        "color": target.color_name,
        "same_color": same,
        "latency_s": r.latency_s,
    }


def plan_trial(w: World, vlm: OfflineVLM, rng, altitude: float, give_coords: bool) -> dict:
    """One plan_path query between a lane point and the target, both in view."""
    target, distractors, _ = scene(w, rng, False)
    for _ in range(200):
        sx, sy = w.lanes[int(rng.integers(len(w.lanes)))]
        d = math.hypot(sx - target.x, sy - target.y)
        if 0.25 * altitude <= d <= 0.9 * altitude and w.town.is_drivable(sx, sy):
            break
    yaw = float(rng.uniform(-math.pi, math.pi))
    pose = (0.5 * (sx + target.x), 0.5 * (sy + target.y), altitude, yaw)
    img = w.camera.render(w.raster, w.town, [target, *distractors], pose)
    size = (img.shape[1], img.shape[0])
    car_px, goal_px = w.camera.world_to_pixel(pose, np.array([[sx, sy], [target.x, target.y]]))
    shown = annotate(img, "car_goal_line", tuple(car_px), tuple(goal_px))
    p = prompts.plan_path(
        size,
        "car_goal_line",
        tuple(car_px) if give_coords else None,
        tuple(goal_px) if give_coords else None,
    )
    r = vlm.query("plan_path", p, [shown])
    wps = np.asarray(r.parsed["waypoints"]) if r.ok else np.zeros((0, 2))
    dense = _densify(wps, 2.0)
    straight = _densify(np.array([car_px, goal_px]), 2.0)

    def on(px: np.ndarray) -> float:
        if not len(px):
            return 0.0
        ground = w.camera.pixel_to_world(pose, px)[:, :2]
        return float(w.town.on_surface(ground, "driving").mean())

    return {
        "altitude": altitude,
        "ok": r.ok,
        "n": len(wps),
        "on_road": on(dense),
        "on_road_straight": on(straight),
        "latency_s": r.latency_s,
        "first_err_px": float(np.hypot(*(wps[0] - car_px))) if r.ok else math.inf,
        "last_err_px": float(np.hypot(*(wps[-1] - goal_px))) if r.ok else math.inf,
    }


def _densify(pts: np.ndarray, step: float) -> np.ndarray:
    if len(pts) < 2:
        return pts
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        k = max(1, int(np.hypot(*(b - a)) / step))
        out.extend(a + (b - a) * t for t in np.linspace(0, 1, k, endpoint=False))
    out.append(pts[-1])
    return np.asarray(out)


def summary(n: int = 25, seed: int = 0) -> dict:
    w = world()
    vlm = OfflineVLM()
    rng = np.random.default_rng(seed)
    out: dict = {}
    for alt in ALTITUDES:
        for same in (False, True):
            trials = [locate_trial(w, vlm, rng, alt, same) for _ in range(n)]
            e = np.array([t["error_m"] for t in trials])
            out[f"locate alt={alt:.0f} same_color={same}"] = {
                "median_m": float(np.median(e)),
                "within_5m": float((e <= 5).mean()),
                "ms": 1000 * float(np.median([t["latency_s"] for t in trials])),
                "descend": float(np.mean([t["height"] == -1 for t in trials])),
            }
    for alt in (60.0, 90.0):
        for give in (True, False):
            trials = [plan_trial(w, vlm, rng, alt, give) for _ in range(n)]
            out[f"plan alt={alt:.0f} coords={give}"] = {
                "ok": float(np.mean([t["ok"] for t in trials])),
                "on_road": float(np.mean([t["on_road"] for t in trials])),
                "on_road_straight_line": float(np.mean([t["on_road_straight"] for t in trials])),
                "ms": 1000 * float(np.median([t["latency_s"] for t in trials])),
            }
    return out


if __name__ == "__main__":
    n = int(sys.argv[sys.argv.index("--n") + 1]) if "--n" in sys.argv else 25
    for k, v in summary(n).items():
        print(f"{k:38s} " + "  ".join(f"{a}={b:.3f}" for a, b in v.items()))
