"""Failure attribution: which stage of the pipeline first deviated from ground truth.

A jointly failed episode is attributed to the first of three stages, in pipeline order
(with one exception, below):

1. ``global_localisation``: the UAV's target localisations (a) anchored on another truck
   (a localisation within ``anchor_radius`` of a distractor truck and nearer to it than
   to the target), (b) were unstable across frames (consecutive world points jumping by
   more than ``unstable_jump`` metres in at least ``unstable_fraction`` of the pairs),
   or (c) never came within ``anchor_radius`` of the target (including no localisation
   at all from a UAV the method controls).
2. ``path_planning``: an accepted planned path of the UGV crosses a building footprint
   or a tree trunk, leaves the map, or runs off the drivable road for more than
   ``max_offroad`` of its length.
3. ``local_execution``: the rest (with a detail: ``collision``, ``close_out_of_time``,
   ``no_plan`` or ``far``).

The exception: when GOAL is drawn at the episode's goal (``goal_source="episode"``, the
released AGC-VLN), the UGV's path does not rest on the UAV's localisation, so an
undrivable accepted path is the UGV's own first deviation and counts as ``path_planning``
even if the UAV also mis-localised (the UAV's failure alone does not fail the team).

Ground truth (the scenario's trucks, the town's buildings, trees, roads and bounds) is
looked up while the episode runs, by :func:`annotate_localisation` and
:func:`check_path`, and stored in the record; :func:`attribute` then reads the record
alone, so ``agc-vln report`` reproduces the attribution without a simulator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from agc_agents.bench.basis import team_config_of
from agc_agents.bench.records import EpisodeRecord

STAGES = ("global_localisation", "path_planning", "local_execution")


@dataclass(frozen=True)
class AttributionConfig:
    """Thresholds of the attribution rules (metres unless stated)."""

    anchor_radius: float = 8.0
    unstable_jump: float = 15.0
    unstable_fraction: float = 0.5
    min_for_stability: int = 3
    max_offroad: float = 0.25
    path_sample_step: float = 0.5
    close_factor: float = 2.0


DEFAULT = AttributionConfig()


# -- ground truth, while the episode runs ------------------------------------------------------


def annotate_localisation(world_xy: Sequence[float] | None, scenario: Any) -> dict[str, Any]:
    """Ground-truth facts about one localisation's world point.

    Returns ``target_distance`` (planar, to the target truck's centre), and the nearest
    distractor truck's ``nearest_distractor`` id and ``distractor_distance`` (None if the
    scenario has no other truck).
    """
    if world_xy is None:
        return {"target_distance": None, "nearest_distractor": None, "distractor_distance": None}
    p = np.asarray(world_xy, dtype=float)[:2]
    t = scenario.target
    out: dict[str, Any] = {"target_distance": float(np.hypot(*(p - (t.x, t.y))))}
    trucks = [v for v in scenario.distractors if v.kind == "truck"]
    if trucks:
        d = [float(np.hypot(v.x - p[0], v.y - p[1])) for v in trucks]
        i = int(np.argmin(d))
        out["nearest_distractor"] = trucks[i].id or f"truck{i}"
        out["distractor_distance"] = d[i]
    else:
        out["nearest_distractor"] = None
        out["distractor_distance"] = None
    return out


_mask_cache: dict[int, tuple[Any, np.ndarray]] = {}


def _building_mask(town: Any) -> np.ndarray:
    """Building footprints rasterised on the town's surface-mask grid (cached per town)."""
    hit = _mask_cache.get(id(town))
    if hit is not None and hit[0] is town:
        return hit[1]
    import cv2

    shape = town.surface_mask("driving").shape
    mask = np.zeros(shape, np.uint8)
    x0, y1 = town.bounds[0], town.bounds[3]
    res = town.MASK_RESOLUTION
    polys = [
        np.round(
            np.column_stack([(b.footprint[:, 0] - x0) / res, (y1 - b.footprint[:, 1]) / res]) * 4
        ).astype(np.int32)
        for b in town.buildings
        if len(b.footprint) >= 3
    ]
    if polys:
        cv2.fillPoly(mask, polys, 1, lineType=cv2.LINE_8, shift=2)
    mask = mask.astype(bool)
    if len(_mask_cache) > 8:
        _mask_cache.clear()
    _mask_cache[id(town)] = (town, mask)
    return mask


def _sample_polyline(points: np.ndarray, step: float) -> np.ndarray:
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        s = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + s * (b - a))
    return np.concatenate(out)


def _segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distance of points ``p`` (M, 2) to segment ``a``-``b``."""
    ab = b - a
    den = float(ab @ ab)
    t = np.zeros(len(p)) if den == 0 else np.clip((p - a) @ ab / den, 0.0, 1.0)
    return np.linalg.norm(a + t[:, None] * ab - p, axis=1)


def check_path(
    points: Sequence[Sequence[float]], town: Any, config: AttributionConfig = DEFAULT
) -> dict[str, Any]:
    """Ground-truth checks of one planned path (world points, (N, 2)) against the town.

    Returns ``buildings`` (segments whose line enters a building footprint), ``trees``
    (segments passing through a trunk), ``off_map`` (a point outside ``town.bounds``),
    ``offroad_fraction`` (share of the path's length off driving lanes), ``length`` (m)
    and ``valid`` (none of these problems).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2) if len(points) else np.zeros((0, 2))
    if len(pts) < 2:
        return {
            "buildings": 0,
            "trees": 0,
            "off_map": False,
            "offroad_fraction": 0.0,
            "length": 0.0,
            "valid": len(pts) > 0,
        }
    x0, y0, x1, y1 = town.bounds
    samples = _sample_polyline(pts, config.path_sample_step)
    off_map = bool(
        np.any(
            (samples[:, 0] < x0)
            | (samples[:, 0] > x1)
            | (samples[:, 1] < y0)
            | (samples[:, 1] > y1)
        )
    )
    bmask = _building_mask(town)
    buildings = 0
    trees = 0
    tree_xy = np.array([[t.x, t.y] for t in town.trees]) if town.trees else np.zeros((0, 2))
    tree_r = np.array([t.trunk_radius for t in town.trees]) if town.trees else np.zeros(0)
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        seg = _sample_polyline(np.stack([a, b]), config.path_sample_step)
        row, col = town.world_to_mask(seg)
        inside = (row >= 0) & (row < bmask.shape[0]) & (col >= 0) & (col < bmask.shape[1])
        if np.any(bmask[row[inside], col[inside]]):
            buildings += 1
        if len(tree_xy) and np.any(_segment_point_distance(a, b, tree_xy) < tree_r):
            trees += 1
    offroad = 1.0 - float(np.mean(town.on_surface(samples, "driving")))
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    return {
        "buildings": buildings,
        "trees": trees,
        "off_map": off_map,
        "offroad_fraction": offroad,
        "length": length,
        "valid": buildings == 0 and trees == 0 and not off_map and offroad <= config.max_offroad,
    }


# -- from the record alone -----------------------------------------------------------------------


def _localisation_fault(record: EpisodeRecord, config: AttributionConfig) -> str | None:
    if "uav" not in record.active_agents():
        return None
    locs = [loc for loc in record.localisations if loc.get("world_xy") is not None]
    if not locs:
        return "no_localisation"
    for loc in locs:
        dd, td = loc.get("distractor_distance"), loc.get("target_distance")
        if dd is not None and td is not None and dd <= config.anchor_radius and dd < td:
            return "wrong_truck"
    if len(locs) >= config.min_for_stability:
        xy = np.array([loc["world_xy"][:2] for loc in locs], dtype=float)
        jumps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        if np.mean(jumps > config.unstable_jump) >= config.unstable_fraction:
            return "unstable"
    tds = [loc["target_distance"] for loc in locs if loc.get("target_distance") is not None]
    if tds and min(tds) > config.anchor_radius:
        return "never_near_target"
    return None


def _planning_fault(record: EpisodeRecord, config: AttributionConfig) -> str | None:
    if "ugv" not in record.active_agents():
        return None
    for p in record.planned_paths:
        if not p.get("accepted", True):
            continue
        c = p.get("check")
        if not c:
            continue
        if c.get("buildings", 0) > 0:
            return "through_building"
        if c.get("trees", 0) > 0:
            return "through_tree"
        if c.get("off_map"):
            return "off_map"
        if c.get("offroad_fraction", 0.0) > config.max_offroad:
            return "off_road"
    return None


def _execution_detail(record: EpisodeRecord, config: AttributionConfig) -> str:
    active = record.active_agents()
    mins = [record.agents[a].min_distance for a in active]
    if mins and min(mins) <= config.close_factor * record.success_radius:
        return "close_out_of_time"
    if "ugv" in active:
        ugv = record.agents["ugv"]
        if any(ugv.collisions_by_kind.get(k, 0) for k in ("building", "tree", "border")):
            return "collision"
        if record.team != "ugv-fpv" and not any(p.get("accepted") for p in record.planned_paths):
            return "no_plan"
    return "far"


def _goal_from_localisation(record: EpisodeRecord) -> bool:
    """Whether the UGV's GOAL came from the UAV's localisation (True unless the record's
    team config says GOAL was drawn at the episode's goal)."""
    return getattr(team_config_of(record), "goal_source", None) != "episode"


def attribute(record: EpisodeRecord, config: AttributionConfig = DEFAULT) -> tuple[str | None, str]:
    """``(stage, detail)`` for a jointly failed ok record; ``(None, "")`` otherwise."""
    if not record.ok or any(record.agents[a].success for a in record.active_agents()):
        return None, ""
    located = _localisation_fault(record, config)
    planned = _planning_fault(record, config)
    if planned and (located is None or not _goal_from_localisation(record)):
        return "path_planning", planned
    if located:
        return "global_localisation", located
    return "local_execution", _execution_detail(record, config)


def attribution_table(
    records: Sequence[EpisodeRecord], config: AttributionConfig = DEFAULT
) -> dict[str, dict[str, Any]]:
    """Per method: failed-episode count and counts / fractions per stage and per detail."""
    out: dict[str, dict[str, Any]] = {}
    for r in records:
        if not r.ok:
            continue
        row = out.setdefault(
            r.method,
            {"failed": 0, "stages": dict.fromkeys(STAGES, 0), "details": {}},
        )
        stage, detail = attribute(r, config)
        if stage is None:
            continue
        row["failed"] += 1
        row["stages"][stage] += 1
        key = f"{stage}/{detail}"
        row["details"][key] = row["details"].get(key, 0) + 1
    for row in out.values():
        n = row["failed"]
        row["fractions"] = {s: (c / n if n else None) for s, c in row["stages"].items()}
    return out
