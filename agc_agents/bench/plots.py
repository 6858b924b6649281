"""Figures from records (matplotlib is an optional extra: ``pip install agc-vln[plots]``).

- :func:`plot_ablation`: success bars per agent with the joint success as a line, one
  group per ablation value (as the paper's Figure 3);
- :func:`plot_ablation_methods`: the joint success of each method along one axis;
- :func:`plot_trajectory`: one episode over the part of its town it happened in
  (:func:`episode_extent`): roads, buildings, trees, target and distractor trucks, the
  start, both agents' trajectories, the UGV's planned paths and the UAV's localisations.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agc_agents.bench.records import EpisodeRecord

UAV_COLOR = "#1f9e3a"
UGV_COLOR = "#1e6fd9"
JOINT_COLOR = "#d62728"


def available() -> bool:
    """Whether matplotlib can be imported."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_ablation(rows: Sequence[Any], axis: str, path: str | os.PathLike, title: str = "") -> Path:
    """Bars of SR_UAV and SR_UGV per ablation value and a line of SR_joint (percent).

    ``rows`` are :class:`~agc_agents.bench.metrics.MethodSummary` objects whose
    ``variant["value"]`` is the ablation value, in the order to plot.
    """
    plt = _pyplot()
    labels = [str(r.variant.get("value")) for r in rows]
    x = np.arange(len(rows))
    uav = [100 * r.SR_UAV if r.SR_UAV is not None else 0.0 for r in rows]
    ugv = [100 * r.SR_UGV if r.SR_UGV is not None else 0.0 for r in rows]
    joint = [100 * r.SR_joint if r.SR_joint is not None else 0.0 for r in rows]
    fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * len(rows) + 2), 3.4), dpi=120)
    w = 0.38
    ax.bar(x - w / 2, uav, w, label="SR_UAV", color=UAV_COLOR, alpha=0.85)
    ax.bar(x + w / 2, ugv, w, label="SR_UGV", color=UGV_COLOR, alpha=0.85)
    ax.plot(x, joint, "o-", color=JOINT_COLOR, label="SR_joint", lw=2)
    for xi, j in zip(x, joint, strict=True):
        ax.annotate(
            f"{j:.0f}",
            (xi, j),
            textcoords="offset points",
            xytext=(0, 6),
            ha="center",
            fontsize=8,
            color=JOINT_COLOR,
        )
    # beside the axes: inside, it covers the rates near 100 % it labels
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return _save_sweep(plt, fig, ax, labels, "success rate (%)", axis, title, path)


def _save_sweep(plt, fig, ax, labels, ylabel: str, axis: str, title: str, path) -> Path:
    """Label a sweep's axes (values along x, percent up), save the figure, close it."""
    ax.set_xticks(np.arange(len(labels)), labels,
                  rotation=20 if max(map(len, labels), default=0) > 8 else 0)  # fmt: skip
    ax.set_ylim(0, 105)
    ax.set_ylabel(ylabel)
    ax.set_xlabel(axis)
    if title:
        ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_ablation_methods(
    teams: dict[str, Sequence[Any]], axis: str, path: str | os.PathLike, title: str = ""
) -> Path:
    """SR_joint of each method (a line each) at each value of one ablation axis.

    ``teams`` maps a method to its :class:`~agc_agents.bench.metrics.MethodSummary` rows
    (``variant["value"]`` the ablation value); values are plotted in order of first
    appearance."""
    plt = _pyplot()
    values: list[Any] = []
    for rows in teams.values():
        values += [r.variant.get("value") for r in rows if r.variant.get("value") not in values]
    x = np.arange(len(values))
    fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * len(values) + 2.5), 3.4), dpi=120)
    for team, rows in teams.items():
        at = {r.variant.get("value"): r.SR_joint for r in rows}
        y = [100 * at[v] if at.get(v) is not None else np.nan for v in values]
        ax.plot(x, y, "o-", lw=2, label=team)
    ax.legend(fontsize=8, loc="lower left")
    return _save_sweep(plt, fig, ax, [str(v) for v in values], "SR_joint (%)", axis, title, path)


@functools.lru_cache(maxsize=4)
def _scenarios(suite: str):
    from agc_env.scenario import load_suite

    return load_suite(suite)


@functools.lru_cache(maxsize=2)
def _town(spec: str):
    from agc_env.town import load_town

    return load_town(spec)


def load_scene(record: EpisodeRecord):
    """``(scenario, town)`` of a record's episode, or None if the simulator is missing."""
    try:
        scenario = _scenarios(record.suite)[record.episode]
        return scenario, _town(scenario.town)
    except (ImportError, AttributeError, IndexError, FileNotFoundError):
        return None


def episode_extent(
    record: EpisodeRecord, scenario, bounds=None, margin: float = 15.0, min_size: float = 60.0
) -> tuple[float, float, float, float]:
    """``(x0, y0, x1, y1)``, world metres: the box around the episode's start, goal, both
    trajectories and the planned paths, ``margin`` metres wider on each side (and at
    least ``min_size`` wide and tall, so a short episode keeps its streets in view),
    within the town's ``bounds`` where it fits."""
    pts = [np.asarray(scenario.ugv_start[:2], float), np.asarray(scenario.goal[:2], float)]
    pts.append(np.asarray(scenario.uav_start[:2], float))
    for a in record.agents.values():
        if a.active and a.trajectory:
            pts.extend(np.asarray(a.trajectory, dtype=float)[:, 1:3])
    for p in record.planned_paths:
        pts.extend(np.asarray(p.get("world_points") or [], dtype=float).reshape(-1, 2))
    xy = np.vstack(pts)
    lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
    grow = np.maximum(0.0, min_size - (hi - lo)) / 2
    lo, hi = lo - grow, hi + grow
    if bounds is not None:  # slide the box inside the town (it never shrinks)
        b_lo, b_hi = np.asarray(bounds[:2], float), np.asarray(bounds[2:], float)
        shift = np.maximum(0.0, b_lo - lo) - np.maximum(0.0, hi - b_hi)
        lo, hi = lo + shift, hi + shift
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def plot_trajectory(record: EpisodeRecord, path: str | os.PathLike, scene=None) -> bool:
    """Draw one episode over the part of its town it happened in (see
    :func:`episode_extent`); False if the town could not be loaded."""
    scene = scene or load_scene(record)
    if scene is None:
        return False
    scenario, town = scene
    plt = _pyplot()
    from matplotlib.patches import Circle, Polygon

    x0, y0, x1, y1 = town.bounds
    ex0, ey0, ex1, ey1 = episode_extent(record, scenario, town.bounds)
    aspect = min(1.6, max(0.6, (ey1 - ey0) / max(ex1 - ex0, 1e-6)))
    fig, ax = plt.subplots(figsize=(7, 7 * aspect), dpi=120)
    ax.set_facecolor("#e8e4da")
    road = town.surface_mask("driving")
    img = np.where(road[..., None], np.array([110, 110, 115]), np.array([232, 228, 218]))
    ax.imshow(
        img.astype(np.uint8),
        extent=(
            x0,
            x0 + road.shape[1] * town.MASK_RESOLUTION,
            y1 - road.shape[0] * town.MASK_RESOLUTION,
            y1,
        ),
        origin="upper",
        zorder=0,
    )
    for b in town.buildings:
        ax.add_patch(
            Polygon(b.footprint, closed=True, fc="#b9a58f", ec="#7a6a58", lw=0.4, zorder=1)
        )
    for t in town.trees:
        ax.add_patch(Circle((t.x, t.y), t.radius, fc="#5b9b4b", ec="none", alpha=0.6, zorder=1))
    for v in scenario.distractors:
        ax.add_patch(
            Polygon(
                v.corners(),
                closed=True,
                fc="#f0a030" if v.kind == "truck" else "#999999",
                ec="k",
                lw=0.4,
                zorder=2,
            )
        )
    ax.add_patch(
        Polygon(scenario.target.corners(), closed=True, fc="#e02020", ec="k", lw=0.6, zorder=3)
    )
    ax.add_patch(
        Circle(
            tuple(scenario.goal[:2]),
            record.success_radius,
            fill=False,
            ec="#e02020",
            ls="--",
            lw=1,
            zorder=3,
        )
    )
    for p in record.planned_paths:
        pts = np.asarray(p.get("world_points") or [], dtype=float).reshape(-1, 2)
        if len(pts) >= 2:
            ok = p.get("accepted", True)
            ax.plot(
                pts[:, 0],
                pts[:, 1],
                "--" if ok else ":",
                color="#f5c400" if ok else "#888",
                lw=1.2,
                zorder=4,
            )
    # the UGV first, the UAV (dashed, with its end marked) on top of it
    for name, color, style in (("ugv", UGV_COLOR, "-"), ("uav", UAV_COLOR, "--")):
        a = record.agents.get(name)
        if a is None or not a.active or not a.trajectory:
            continue
        tr = np.asarray(a.trajectory, dtype=float)
        z = 6 if name == "uav" else 5
        ax.plot(
            tr[:, 1],
            tr[:, 2],
            style,
            color=color,
            lw=1.8,
            zorder=z,
            label=f"{name.upper()} ({'arrived' if a.success else 'failed'})",
        )
        ax.plot(tr[0, 1], tr[0, 2], "o", color=color, ms=5, zorder=z)
        ax.plot(tr[-1, 1], tr[-1, 2], "s", color=color, ms=4, zorder=z)
    start = scenario.ugv_start[:2]
    ax.annotate(
        "start",
        start,
        xytext=(8, 8),
        textcoords="offset points",
        fontsize=8,
        fontweight="bold",
        zorder=7,
        bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
    )
    ax.plot(*start, "o", mfc="white", mec="k", ms=7, zorder=7)
    ax.annotate(
        "goal",
        tuple(scenario.goal[:2]),
        xytext=(8, -12),
        textcoords="offset points",
        fontsize=8,
        fontweight="bold",
        color="#b01010",
        zorder=7,
        bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
    )
    locs = [loc for loc in record.localisations if loc.get("world_xy") is not None]
    if locs:
        xy = np.array([loc["world_xy"][:2] for loc in locs], dtype=float)
        ax.plot(xy[:, 0], xy[:, 1], "x", color="#9b1fb0", ms=6, zorder=6, label="UAV localisations")
    ax.set_xlim(ex0, ex1)
    ax.set_ylim(ey0, ey1)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m, east)")
    ax.set_ylabel("y (m, north)")
    stage = f", failure: {record.failure_stage}" if record.failure_stage else ""
    ax.set_title(
        f"{record.method} · {record.suite} #{record.episode} run {record.run}{stage}", fontsize=9
    )
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return True
