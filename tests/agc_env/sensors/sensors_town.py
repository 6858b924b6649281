"""A small hand-built town for the sensor tests: a cross of two roads with dressing."""

from __future__ import annotations

import numpy as np

from agc_env.town.model import (
    Building,
    LaneCenterline,
    Marking,
    RoadGraph,
    Town,
    Tree,
    Vehicle,
)

EW_HALF = 7.0  # east-west road: two lanes each way, 3.5 m
NS_HALF = 3.5  # north-south road: one lane each way
SHOULDER = 0.6
WALK = 3.0
EXTENT = 100.0


def rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Axis-aligned rectangle, CCW."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def box(cx: float, cy: float, length: float, width: float, yaw: float = 0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    loc = np.array([[1, -1], [1, 1], [-1, 1], [-1, -1]]) * [length / 2, width / 2]
    return loc @ np.array([[c, -s], [s, c]]).T + [cx, cy]


def synthetic_town(name: str = "synthetic-cross") -> Town:
    e, n, sh, w, ext = EW_HALF, NS_HALF, SHOULDER, WALK, EXTENT
    driving = [rect(-ext, -e, ext, e), rect(-n, -ext, n, ext)]
    shoulder, sidewalk = [], []
    for sg in (-1, 1):
        for x_in, x_out in ((-ext, -(n + sh + w)), (n + sh + w, ext)):
            y_sh = sorted((sg * e, sg * (e + sh)))
            y_sw = sorted((sg * (e + sh), sg * (e + sh + w)))
            shoulder.append(rect(x_in, y_sh[0], x_out, y_sh[1]))
            sidewalk.append(rect(x_in, y_sw[0], x_out, y_sw[1]))
        for y_in, y_out in ((-ext, -(e + sh + w)), (e + sh + w, ext)):
            x_sh = sorted((sg * n, sg * (n + sh)))
            x_sw = sorted((sg * (n + sh), sg * (n + sh + w)))
            shoulder.append(rect(x_sh[0], y_in, x_sh[1], y_out))
            sidewalk.append(rect(x_sw[0], y_in, x_sw[1], y_out))
    for sx in (-1, 1):
        for sy in (-1, 1):
            xs_ = sorted((sx * n, sx * (n + sh + w)))
            ys_ = sorted((sy * e, sy * (e + sh + w)))
            sidewalk.append(rect(xs_[0], ys_[0], xs_[1], ys_[1]))
    median = [rect(40.0, -0.6, 90.0, 0.6)]
    lanes = {"driving": driving, "shoulder": shoulder, "sidewalk": sidewalk, "median": median}

    xs = np.linspace(-ext, ext, 81)
    ys = np.linspace(-ext, ext, 81)
    centerlines = [
        LaneCenterline("ew_-1", "ew", np.column_stack([xs, np.full_like(xs, -1.75)]), 3.5),
        LaneCenterline("ew_-2", "ew", np.column_stack([xs, np.full_like(xs, -5.25)]), 3.5),
        LaneCenterline("ew_1", "ew", np.column_stack([xs[::-1], np.full_like(xs, 1.75)]), 3.5),
        LaneCenterline("ew_2", "ew", np.column_stack([xs[::-1], np.full_like(xs, 5.25)]), 3.5),
        LaneCenterline("ns_-1", "ns", np.column_stack([np.full_like(ys, 1.75), ys]), 3.5),
        LaneCenterline("ns_1", "ns", np.column_stack([np.full_like(ys, -1.75), ys[::-1]]), 3.5),
    ]
    nodes = np.concatenate([c.points for c in centerlines])
    edges = []
    k = 0
    for c in centerlines:
        for i in range(len(c.points) - 1):
            edges.append((k + i, k + i + 1, float(np.linalg.norm(c.points[i + 1] - c.points[i]))))
        k += len(c.points)
    graph = RoadGraph(nodes=nodes, edges=edges)

    jx, jy = n + sh + w, e + sh + w
    crosswalks = [
        rect(n + sh + 0.5, -e, n + sh + 4.0, e),
        rect(-n - sh - 4.0, -e, -n - sh - 0.5, e),
        rect(-n, e + sh + 0.5, n, e + sh + 4.0),
        rect(-n, -e - sh - 4.0, n, -e - sh - 0.5),
    ]
    markings = []
    for x0, x1 in ((-ext, -jx), (jx, ext)):
        markings.append(Marking(np.array([[x0, 0.0], [x1, 0.0]]), "double", "yellow", 0.12))
        for y in (-3.5, 3.5):
            markings.append(Marking(np.array([[x0, y], [x1, y]]), "dashed", "white", 0.12))
        for y in (-e + 0.2, e - 0.2):
            markings.append(Marking(np.array([[x0, y], [x1, y]]), "solid", "white", 0.15))
    for y0, y1 in ((-ext, -jy), (jy, ext)):
        markings.append(Marking(np.array([[0.0, y0], [0.0, y1]]), "dashed", "yellow", 0.12))
    markings.append(Marking(np.array([[jx + 0.2, -e], [jx + 0.2, 0.0]]), "solid", "white", 0.4))

    rng = np.random.default_rng(3)
    roofs = [(150, 70, 60), (120, 122, 126), (170, 150, 110), (90, 100, 120), (200, 196, 186)]
    buildings = []
    for qx in (-1, 1):
        for qy in (-1, 1):
            for i in range(3):
                cx = qx * (22 + 24 * i)
                cy = qy * 24
                h = float(rng.uniform(8, 40))
                buildings.append(
                    Building(
                        rect(cx - 8, cy - 6, cx + 8, cy + 6),
                        h,
                        roofs[len(buildings) % len(roofs)],
                        (196, 184, 168),
                    )
                )
    # a non-convex (L-shaped) tower
    buildings.append(
        Building(
            np.array([[20, 40], [50, 40], [50, 52], [32, 52], [32, 70], [20, 70]], float),
            55.0,
            (110, 130, 150),
            (170, 176, 184),
        )
    )
    trees = [Tree(float(x), 13.5, 2.6, 7.5) for x in np.arange(-90, -12, 9.0)]
    trees += [Tree(float(x), -13.5, 2.2, 6.5) for x in np.arange(14, 90, 11.0)]
    trees += [Tree(float(x), float(y), 3.0, 9.0) for x, y in [(-70, -70), (-60, -80), (-80, -58)]]
    parked = [
        Vehicle(-40.0, 6.0, np.pi, 4.4, 1.9, 1.5, (200, 200, 200), "silver", "car", "p0"),
        Vehicle(-32.0, 6.0, np.pi, 4.2, 1.8, 1.5, (40, 60, 160), "blue", "car", "p1"),
        Vehicle(30.0, -6.0, 0.0, 4.6, 1.9, 1.9, (230, 230, 230), "white", "van", "p2"),
    ]
    areas = {
        "grass": [rect(-95, -95, -30, -40)],
        "plaza": [rect(30, -95, 90, -40)],
        "parking": [rect(-95, 40, -50, 90)],
    }
    return Town(
        name=name,
        lanes=lanes,
        centerlines=centerlines,
        graph=graph,
        junctions=[rect(-n, -e, n, e)],
        crosswalks=crosswalks,
        markings=markings,
        buildings=buildings,
        trees=trees,
        parked=parked,
        areas=areas,
        bounds=(-110.0, -110.0, 110.0, 110.0),
        source="synthetic",
    )
