"""One AGC-VLN episode with the offline VLM: an MP4 of the run and every shared map.

Writes to ``--out`` (default ``runs/agc_vln_episode``):

- ``episode.mp4``: the overview and both camera views, ``--fps`` frames per sim second;
- ``map_NNN_tT.png``: each shared map the UAV sent, exactly as the UGV's VLM saw it;
- ``plan_NNN_tT.png``: the same map with the path the UGV planned on it (magenta,
  numbered waypoints) when it planned on it, the reject reason in the corner if rejected;
- ``log.json``: the team's episode log.

    python examples/agc_vln_episode.py --episode 0 --set annotation=goal --set uav.k_p=1.5
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import imageio.v2 as imageio
import numpy as np

import agc_env
from agc_agents import make_team

PATH_COLOR = (255, 0, 255)


def draw_plan(image: np.ndarray, plan: dict) -> np.ndarray:
    """``image`` with a planned pixel path (and its reject reason, if any) drawn on it."""
    out = image.copy()
    pts = np.round(np.asarray(plan["pixels"], float).reshape(-1, 2)).astype(int)
    for a, b in zip(pts[:-1], pts[1:], strict=False):
        cv2.line(out, tuple(map(int, a)), tuple(map(int, b)), PATH_COLOR, 3, cv2.LINE_AA)
    for i, p in enumerate(pts):
        cv2.circle(out, tuple(map(int, p)), 6, PATH_COLOR, -1, cv2.LINE_AA)
        cv2.putText(
            out,
            str(i + 1),
            (int(p[0]) + 8, int(p[1]) - 6),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.6,
            PATH_COLOR,
            2,
            cv2.LINE_AA,
        )
    status = "accepted" if plan["accepted"] else f"rejected: {plan['reject_reason']}"
    cv2.putText(
        out,
        status,
        (12, out.shape[0] - 16),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.8,
        PATH_COLOR,
        2,
        cv2.LINE_AA,
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/agc_vln_episode")
    parser.add_argument("--fps", type=float, default=2.0, help="video frames per sim second")
    parser.add_argument("--no-video", action="store_true")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a team option, e.g. annotation=goal or ugv.tracking.reach_radius=3",
    )
    args = parser.parse_args()
    options = dict(kv.split("=", 1) for kv in args.set)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    env = agc_env.parallel_env(
        suite="town10hd",
        episodes=args.episode,
        seed=args.seed,
        render_mode=None if args.no_video else "rgb_array",
    )
    team = make_team("agc-vln", keep_maps=True, **options)
    observations, infos = env.reset(seed=args.seed)
    team.reset(infos)
    print("instruction:", infos["ugv"]["instruction"])
    video = (
        None
        if args.no_video
        else imageio.get_writer(
            out / "episode.mp4", fps=args.fps, codec="libx264", macro_block_size=1
        )
    )
    next_frame = 0.0
    while env.agents:
        t = infos["uav"]["time"]
        if video is not None and t >= next_frame - 1e-9:
            video.append_data(env.render())  # even sides: yuv420 takes it as it is
            next_frame += 1.0 / args.fps
        observations, rewards, terminations, truncations, infos = env.step(
            team.act(observations, infos)
        )
    if video is not None:
        video.close()

    log = team.episode_log()
    plans = {p["map_time"]: p for p in log["ugv"]["paths"] if p["map_time"] is not None}
    for i, shared in enumerate(team.board.history):
        name = f"{i:03d}_t{shared.time:05.1f}.png"
        imageio.imwrite(out / f"map_{name}", shared.image)
        if shared.time in plans and plans[shared.time]["pixels"]:
            imageio.imwrite(out / f"plan_{name}", draw_plan(shared.image, plans[shared.time]))
    (out / "log.json").write_text(json.dumps(log, indent=1))
    for agent in ("uav", "ugv"):
        info = infos[agent]
        print(
            f"{agent}: success={info['success']} arrival={info['arrival_time']} "
            f"distance={info['distance']:.1f} m collisions={info['collisions']}"
        )
    print(
        f"{len(team.board.history)} maps, "
        f"{sum(p['accepted'] for p in log['ugv']['paths'])} accepted paths -> {out}"
    )


if __name__ == "__main__":
    main()
