"""Render the README's pictures into docs/images/.

- ``overview.png``: the env's ``rgb_array`` frame (overview beside both camera views)
  at the start of an episode;
- ``shared_map_levels.png``: the UAV's shared map at each annotation level, as the
  UGV's VLM receives it.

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
    for level in LEVELS:
        panel = annotate(image, level, car, goal, sim.distance("uav"), car_to_goal)
        panel = cv2.resize(panel, (640, 480), interpolation=cv2.INTER_AREA)
        cv2.putText(panel, level, (12, 466), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (0, 0, 0), 5)
        cv2.putText(panel, level, (12, 466), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (255, 255, 255), 2)
        panels.append(panel)
    panels.append(np.full_like(panels[0], 255))
    grid = np.vstack([np.hstack(panels[:3]), np.hstack(panels[3:])])
    save(args.out / "shared_map_levels.png", grid)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
