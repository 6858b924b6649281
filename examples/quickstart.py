"""Quickstart: one Town10HD episode with random actions, through PettingZoo's parallel API.

python examples/quickstart.py [--seconds 20]
"""

from __future__ import annotations

import argparse

import agc_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--seconds", type=float, default=20.0, help="sim time to run")
    args = parser.parse_args()

    env = agc_env.parallel_env(suite="town10hd", episodes=args.episode, seed=0)
    observations, infos = env.reset(seed=0)
    print("instruction:", infos["ugv"]["instruction"])
    print("observation keys:", sorted(observations["uav"]))
    while env.agents and infos["uav"]["time"] < args.seconds:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
    for agent in ("uav", "ugv"):
        info = infos[agent]
        print(
            f"{agent}: t={info['time']:.1f} s  distance to goal {info['distance']:.1f} m  "
            f"collisions {info['collisions']}  path {info['path_length']:.1f} m"
        )


if __name__ == "__main__":
    main()
