"""Benchmark a team of your own: register a factory, then run it beside the built-in teams.

A team factory is ``factory(vlm=None, **options)``: it gets the benchmark's VLM client
(use it or not) and the ``--set team.KEY=VALUE`` options, and returns a team, or a dict
of per-agent policies (objects with ``act(observation, info)``, or plain functions).

    python examples/custom_team.py --episodes 0-1            # register_team + run_benchmark
    cd examples && agc-vln bench --methods custom_team:greedy_team,agc-vln --episodes 0-1 \\
        --runs 1 --set team.gain=3                            # the same from the command line

Installed packages can also name their teams in ``pyproject.toml``:
``[project.entry-points."agc_vln.teams"] greedy = "mypkg.teams:greedy_team"``.
"""

from __future__ import annotations

import argparse
import math
import tempfile

import numpy as np

from agc_agents import register_team
from agc_agents.uav import ThreeDSPF


def towards_goal(gain: float):
    """A UGV policy as a plain function: steer at the goal coordinate (world frame)."""

    def act(observation, info):
        x, y, _, yaw = observation["pose"][:4]
        gx, gy, _ = observation["goal"]
        error = math.atan2(gy - y, gx - x) - yaw
        error = (error + math.pi) % (2 * math.pi) - math.pi  # positive = goal to the left
        steer = float(np.clip(-gain * error, -1, 1))  # steer + turns right
        return np.array([min(1.0, math.hypot(gx - x, gy - y) / 20), steer, 0.0], np.float32)

    return act


def greedy_team(vlm=None, gain: float = 2.0):
    """The AGC-VLN drone (3D-SPF on the benchmark's VLM) with a car that drives straight
    at the goal: a baseline that needs no road planning."""
    from agc_agents.vlm.offline import OfflineVLM

    return {"uav": ThreeDSPF(vlm or OfflineVLM()), "ugv": towards_goal(float(gain))}


register_team("greedy", greedy_team)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", default="0-1", help='indices: "0-9", "3,7" (default 0-1)')
    ap.add_argument("--gain", type=float, default=2.0, help="the car's steering gain")
    ap.add_argument("--out", default=None, help="run directory (default: a temporary one)")
    args = ap.parse_args(argv)

    from agc_agents.bench import BenchConfig, run_benchmark
    from agc_agents.cli import parse_episodes

    out = args.out or tempfile.mkdtemp(prefix="custom-team-")
    config = BenchConfig(
        out=out,
        methods=("greedy", "agc-vln"),
        runs=1,
        episodes=parse_episodes(args.episodes),
        team_options={"gain": args.gain},
        env_options={"time_budget": 60.0},
        figures=False,
    )
    report = run_benchmark(config)
    print(report.table)
    print(f"records: {out}/episodes.jsonl")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
