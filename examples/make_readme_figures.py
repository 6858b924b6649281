"""Render the README's pictures into docs/images/.

- ``overview.png``: the env's ``rgb_array`` frame (overview beside both camera views)
  at the start of an episode;
- ``shared_map_levels.png``: the UAV's shared map at each annotation level, as the
  UGV's VLM receives it, and a legend of the marks (drawn by the same code).

    python examples/make_readme_figures.py --episode 0
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import cv2
import numpy as np

import agc_env
from agc_agents.shared_map import LEVELS, annotate

OUT = Path(__file__).resolve().parents[1] / "docs" / "images"


def save(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    print("wrote", path)


def legend_panel(width: int, height: int, uav_to_goal_m: float, car_to_goal_m: float):
    """The shared map's marks and what they mean, each drawn alone by ``annotate`` on a
    plain asphalt-grey image of the camera's size (so at the scale of the other panels)."""
    blank = np.full((height, width, 3), (58, 60, 64), np.uint8)
    c = (width // 2, height // 2)
    rows = [  # (the mark drawn alone, what it means, the levels that draw it)
        (
            annotate(blank, "car_goal", c, None),
            "CAR: the car's reported position",
            "car_goal, car_goal_line, full",
        ),
        (
            annotate(blank, "goal", None, c),
            "GOAL: the episode's goal coordinate",
            "every level but none",
        ),
        (
            annotate(blank, "car_goal_line", (c[0] - 70, c[1] + 35), (c[0] + 40, c[1] - 35)),
            "CAR-GOAL line: for reference, not a road",
            "car_goal_line, full",
        ),
        (annotate(blank, "full"), "cross: the drone (the image centre)", "full"),
        (
            annotate(blank, "full", None, None, uav_to_goal_m, car_to_goal_m),
            "text: both distances to the goal",
            "full",
        ),
    ]
    panel = blank.copy()
    row_h, tile_w = height // len(rows), 280
    for i, (mark, meaning, levels) in enumerate(rows):
        last = i == len(rows) - 1  # the text sits at the top left, the other marks centred
        y0, x0 = (0, 0) if last else (c[1] - row_h // 2, c[0] - tile_w // 2)
        top = i * row_h
        panel[top : top + row_h, 20 : 20 + tile_w] = mark[y0 : y0 + row_h, x0 : x0 + tile_w]
        for j, line in enumerate((meaning, f"levels: {levels}")):
            org = (40 + tile_w, top + row_h // 2 - 8 + 46 * j)
            scale, color = (1.05, (255, 255, 255)) if j == 0 else (0.85, (200, 200, 200))
            cv2.putText(panel, line, org, cv2.FONT_HERSHEY_SIMPLEX, scale, color, 2, cv2.LINE_AA)
    return panel


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episode", type=int, default=0)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)

    env = agc_env.parallel_env(episodes=args.episode, render_mode="rgb_array")
    env.reset(seed=0)
    # A few seconds in, so the car has moved off its start and trajectories show.
    for _ in range(60):
        env.step({"uav": np.array([0.0, 0.0, 0.0, 0.0]), "ugv": np.array([0.6, 0.0, 0.0])})
    save(args.out / "overview.png", env.render())

    sim = env.unwrapped.sim
    pose = (*sim.drone.position, sim.drone.yaw)
    image = sim.render_camera("uav")
    car, goal = sim.down_cam.world_to_pixel(pose, np.array([sim.position("ugv"), sim.goal]))
    car_to_goal = math.dist(sim.position("ugv")[:2], sim.goal[:2])
    panels = []
    maps = [annotate(image, lv, car, goal, sim.distance("uav"), car_to_goal) for lv in LEVELS]
    legend = legend_panel(*image.shape[1::-1], sim.distance("uav"), car_to_goal)
    for name, panel in [*zip(LEVELS, maps), ("legend", legend)]:
        panel = cv2.resize(panel, (640, 480), interpolation=cv2.INTER_AREA)
        cv2.putText(panel, name, (12, 466), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (0, 0, 0), 5)
        cv2.putText(panel, name, (12, 466), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (255, 255, 255), 2)
        panels.append(panel)
    grid = np.vstack([np.hstack(panels[:3]), np.hstack(panels[3:])])
    save(args.out / "shared_map_levels.png", grid)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
