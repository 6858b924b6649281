"""Plug your own policy in: a hand-written UGV beside the AGC-VLN drone (3D-SPF).

Any object with ``reset(info)`` and ``act(observation, info) -> action`` is a policy;
:class:`agc_agents.Team` combines one per agent into a team.

    python examples/custom_policy.py [--episode 3]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import agc_env
from agc_agents import Team
from agc_agents.uav import ThreeDSPF
from agc_agents.vlm.offline import OfflineVLM


class TowardsGoal:
    """A naive UGV: steer towards the goal coordinate, slow down near it (world frame)."""

    def reset(self, info):
        pass

    def act(self, observation, info):
        x, y, _, yaw = observation["pose"][:4]
        gx, gy, _ = observation["goal"]
        error = math.atan2(gy - y, gx - x) - yaw
        error = (error + math.pi) % (2 * math.pi) - math.pi  # positive = goal to the left
        distance = math.hypot(gx - x, gy - y)
        steer = float(np.clip(-2.0 * error, -1, 1))  # steer + turns right
        return np.array([min(1.0, distance / 20), steer, 0.0], np.float32)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episode", type=int, default=3, help="Town10HD episode (default 3)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    env = agc_env.parallel_env(suite="town10hd", episodes=args.episode, seed=args.seed)
    team = Team({"uav": ThreeDSPF(OfflineVLM()), "ugv": TowardsGoal()}, name="3dspf+greedy")
    observations, infos = env.reset(seed=args.seed)
    team.reset(infos)
    while env.agents:
        observations, rewards, terminations, truncations, infos = env.step(
            team.act(observations, infos)
        )
    for agent in ("uav", "ugv"):
        info = infos[agent]
        print(f"{agent}: success={info['success']} distance={info['distance']:.1f} m")
    print("UAV localisations:", len(team.episode_log()["uav"]["localisations"]))


if __name__ == "__main__":
    main()
