"""Both agents as RLlib agents: PPO on the AirGround ParallelEnv through ParallelPettingZooEnv.

The integration point for users who train at scale: the drone and the car get one RLlib
module each (``uav_policy``, ``ugv_policy``). Observations here are the env's vectors
only (own pose, teammate pose, goal; cameras off), scaled into [-1, 1]: a from-scratch
policy over 1280x960 frames is not something to run on a laptop. Swap
:class:`VectorObservations` for your own encoder to train on pixels.

Needs the ``ray`` extra. Note that ``ray[rllib]`` pins its own Gymnasium version (2.60:
gymnasium 1.2.2), so install it in its own virtual environment::

    python -m venv --system-site-packages .venv-ray
    .venv-ray/bin/pip install "ray[rllib]"
    .venv-ray/bin/python examples/rllib_multiagent.py --iterations 3

Each iteration prints the mean episode return per agent; ``--checkpoint DIR`` saves the
algorithm at the end.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.wrappers import BaseParallelWrapper

import agc_env

POS_SCALE = 200.0  # m
VEL_SCALE = 12.0  # m/s


class VectorObservations(BaseParallelWrapper):
    """Replaces each agent's Dict observation by one float32 vector in [-1, 1]:
    own pose (8, x and y zeroed), teammate pose (8) and goal offset (3), positions
    relative to the agent's own, divided by :data:`POS_SCALE`, velocities by :data:`VEL_SCALE`."""

    SIZE = 19

    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (self.SIZE,), np.float32)

    def _vector(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        own, mate, goal = obs["pose"], obs["teammate"], obs["goal"]
        scale = np.array([POS_SCALE] * 3 + [np.pi] + [VEL_SCALE] * 3 + [np.pi])

        def rel(pose: np.ndarray) -> np.ndarray:
            p = pose.astype(float).copy()
            p[:3] -= own[:3]
            return p

        own_abs = own.astype(float).copy()
        own_abs[:2] = 0.0  # absolute x, y say little across towns; altitude is kept
        v = np.concatenate(
            [own_abs / scale, rel(mate) / scale, (goal.astype(float) - own[:3]) / POS_SCALE]
        )
        return np.clip(v, -1.0, 1.0).astype(np.float32)

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return {a: self._vector(o) for a, o in obs.items()}, self._plain(infos)

    def step(self, actions: dict[str, Any]):
        obs, rew, term, trunc, infos = self.env.step(actions)
        return {a: self._vector(o) for a, o in obs.items()}, rew, term, trunc, self._plain(infos)

    @staticmethod
    def _plain(infos: dict[str, dict]) -> dict[str, dict]:
        keep = ("time", "distance", "success", "collisions")
        return {a: {k: i[k] for k in keep if k in i} for a, i in infos.items()}


def make_env(env_config: dict[str, Any]):
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    env = agc_env.parallel_env(
        suite=env_config.get("suite", "town10hd"),
        episodes=int(env_config.get("episode", 0)),
        config_overrides={
            "uav_camera.enabled": False,
            "ugv_camera.enabled": False,
            "time_budget": float(env_config.get("time_budget", 30.0)),
            "termination": "either",
        },
    )
    return ParallelPettingZooEnv(VectorObservations(env))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--suite", default="town10hd")
    ap.add_argument("--episode", type=int, default=0)
    ap.add_argument("--time-budget", type=float, default=30.0, help="sim seconds per episode")
    ap.add_argument("--batch", type=int, default=1200, help="env steps per iteration")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--checkpoint", default=None)
    args = ap.parse_args(argv)

    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    register_env("agc_vln_vector", make_env)
    env_config = {"suite": args.suite, "episode": args.episode, "time_budget": args.time_budget}
    config = (
        PPOConfig()
        .environment("agc_vln_vector", env_config=env_config)
        .env_runners(num_env_runners=0, rollout_fragment_length="auto")
        .multi_agent(
            policies={"uav_policy", "ugv_policy"},
            policy_mapping_fn=lambda agent_id, *a, **k: f"{agent_id}_policy",
        )
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={"uav_policy": RLModuleSpec(), "ugv_policy": RLModuleSpec()}
            )
        )
        .training(train_batch_size=args.batch, minibatch_size=args.batch // 4, num_epochs=2)
        .debugging(seed=args.seed)
    )
    algo = config.build_algo()
    for i in range(args.iterations):
        result = algo.train()
        runners = result.get("env_runners", {})
        per_agent = runners.get("agent_episode_returns_mean", {})
        print(
            f"iteration {i + 1}: env steps {result.get('num_env_steps_sampled_lifetime')}, "
            f"episode return {runners.get('episode_return_mean')}, per agent "
            + ", ".join(f"{k} {v:.2f}" for k, v in sorted(per_agent.items()))
        )
    if args.checkpoint:
        print("checkpoint:", algo.save(args.checkpoint))
    algo.stop()
    ray.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
