"""Train the car's local driver with PPO on UGVNav-v0, then compare it with the rule-based tracker.

The learned part is the path tracker of AGC-VLN: given a road plan (world waypoints), it
drives the plan without crashing or stalling. Training uses ``UGVNav-v0`` with vector
observations (:func:`agc_env.gym.path_features`) on the ground-truth road plans of the
training episodes.

Evaluation drives the road plans of held-out episodes with both trackers through the
same loop: the AirGround ParallelEnv, the drone hovering, each tracker fed the car's
observed pose. It reports success (within 5 m of the goal in time), collisions, time to
arrival and final distance. The default held-out sets are the published Town10HD pairs
40-49 (never trained on, nor any pair within 10 m of them) and 30 pairs on a
procedural town never seen in training.

    python examples/train_ugv_ppo.py --steps 200000 --out results/ugv_ppo
    python examples/train_ugv_ppo.py --eval-only results/ugv_ppo/ugv_ppo.zip

The saved model drops into the AGC-VLN team:
``agc-vln bench --methods agc-vln --set team.ugv.tracker=ppo:results/ugv_ppo/ugv_ppo.zip``.
Needs the ``rl`` extra (stable-baselines3, torch).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

import agc_env
from agc_agents.learned import load_tracker, save_tracker
from agc_agents.ugv import PathTracker
from agc_env.gym import UGVNavEnv, road_plan


def bench_command(model: Path) -> str:
    """The ``agc-vln bench`` command that runs AGC-VLN with ``model`` as the car's tracker
    (a team option: ``team.ugv.tracker``; only AGC-VLN's car follows planned paths)."""
    import shlex

    return shlex.join(
        ["agc-vln", "bench", "--methods", "agc-vln", "--set", f"team.ugv.tracker=ppo:{model}"]
    )


def parse_range(text: str) -> list[int]:
    """``"0-39"`` or ``"1,4,7"`` or ``"0-9,20-29"`` -> indices."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi) + 1) if hi else [int(lo)])
    return out


def suite_name(name: str) -> str:
    """``town10hd-random`` is 50 random pairs on Town10HD (the shipped ``.xodr``)."""
    if name == "town10hd-random":
        return str(resources.files("agc_env").joinpath("data/Town10HD.xodr"))
    return name


def parse_sets(items: Sequence[str]) -> list[tuple[str, list[int]]]:
    """``SUITE@RANGE`` items -> (suite, indices)."""
    out = []
    for item in items:
        name, _, rng = item.rpartition("@")
        out.append((suite_name(name), parse_range(rng)))
    return out


def training_set(args: argparse.Namespace) -> tuple[list[str], list[int]]:
    """Training suites and indices into their concatenation, minus any held-out scenario
    and any pair in the same town within 10 m (start and goal) of a held-out one."""
    suites = [suite_name(n) for n in args.train_suites.split(",")]
    pool = [sc for name in suites for sc in agc_env.load_suite(name)]
    held = [agc_env.get_scenario(s, i) for s, idx in parse_sets(args.eval) for i in idx]
    wanted = parse_range(args.train_episodes) if args.train_episodes else range(len(pool))

    def close(a, b) -> bool:
        ds = np.hypot(*np.subtract(a.ugv_start[:2], b.ugv_start[:2]))
        dg = np.hypot(*np.subtract(a.goal[:2], b.goal[:2]))
        same_town = a.town == b.town or {a.town, b.town} <= {
            "town10hd",
            suite_name("town10hd-random"),
        }
        return a.id == b.id or (same_town and ds < 10 and dg < 10)

    keep = [i for i in wanted if not any(close(pool[i], h) for h in held)]
    print(
        f"training on {len(keep)} scenarios of {args.train_suites}"
        f" ({len(wanted) - len(keep)} dropped as held-out or too close to one)"
    )
    return suites, keep


class Progress(BaseCallback):
    """Prints the last 100 episodes' return, success and collisions every ~10% of training."""

    def __init__(self, total: int):
        super().__init__()
        self.every = max(1, total // 10)
        self.next = self.every
        self.done: list[tuple[float, bool, int]] = []

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            ep = info.get("episode")  # set by SB3's Monitor at episode end
            if ep is not None:
                self.done.append((ep["r"], info["is_success"], info["collisions"]))
        if self.num_timesteps >= self.next and self.done:
            r, s, c = zip(*self.done[-100:], strict=True)
            print(
                f"  {self.num_timesteps:>7} steps: return {np.mean(r):6.2f}, "
                f"success {np.mean(s):.2f}, collisions/ep {np.mean(c):.2f}",
                flush=True,
            )
            self.next += self.every
        return True


def train(args: argparse.Namespace, out: Path) -> Path:
    torch.set_num_threads(1)
    suites, episodes = training_set(args)
    kwargs = {
        "suite": suites,
        "episodes": episodes,
        "obs_mode": "vector",
        "action_mode": args.action,
        "frame_skip": args.frame_skip,
        "time_limit": args.time_limit,
        "waypoint_noise": args.waypoint_noise,
    }
    vec = make_vec_env(
        UGVNavEnv,
        n_envs=args.n_envs,
        seed=args.seed,
        env_kwargs=kwargs,
        vec_env_cls=SubprocVecEnv if args.subproc else None,
    )
    width = [int(w) for w in args.net.split(",")]
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=args.n_steps,
        batch_size=args.batch,
        n_epochs=args.epochs,
        gamma=args.gamma,
        gae_lambda=0.95,
        ent_coef=args.ent_coef,
        learning_rate=args.lr,
        policy_kwargs={"net_arch": width},
        seed=args.seed,
        verbose=0,
        device="cpu",
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.steps, callback=Progress(args.steps))
    wall = time.perf_counter() - t0
    rate = model.num_timesteps / wall
    print(f"trained {model.num_timesteps} steps in {wall:.0f} s ({rate:.0f} steps/s)")
    path = save_tracker(model, out / "ugv_ppo.zip", UGVNavEnv(**kwargs))
    record = {"args": vars(args), "scenarios": len(episodes), "steps": model.num_timesteps}
    (out / "train.json").write_text(json.dumps({**record, "wall_s": wall}, indent=1))
    vec.close()
    return path


class FollowPlan:
    """A UGV policy (agc_agents.policy.Policy) that drives a fixed world path with a
    tracker: what the AGC-VLN UGV does once it holds a plan."""

    def __init__(self, make_tracker: Callable[[], Any], waypoints: np.ndarray):
        self.make_tracker = make_tracker
        self.waypoints = waypoints

    def reset(self, info) -> None:
        self.tracker = self.make_tracker()
        self.started = False

    def act(self, observation, info) -> np.ndarray:
        t = float(info["time"])
        if info.get("success"):
            return np.array([0.0, 0.0, 1.0], np.float32)
        if not self.started:
            self.tracker.start(self.waypoints, t)
            self.started = True
        return np.asarray(self.tracker.update(t, observation["pose"]), np.float32)


def drive(make_tracker: Callable[[], Any], suite: str, episode: int, time_limit: float) -> dict:
    """One episode: the tracker drives the road plan; the drone hovers."""
    env = agc_env.parallel_env(
        suite=suite,
        episodes=episode,
        config_overrides={
            "uav_camera.enabled": False,
            "ugv_camera.enabled": False,
            "time_budget": time_limit,
        },
    )
    sc = env.scenario
    start = np.asarray(sc.ugv_start[:2])
    plan = road_plan(env.sim.town, start, sc.goal[:2])
    policy = FollowPlan(make_tracker, plan)
    obs, infos = env.reset(seed=episode)
    policy.reset(infos["ugv"])
    info = infos["ugv"]
    while "ugv" in env.agents and not info["success"]:
        ugv = policy.act(obs["ugv"], infos["ugv"])
        obs, _, _, _, infos = env.step({"uav": np.zeros(4, np.float32), "ugv": ugv})
        info = infos["ugv"]
    heading = np.arctan2(*(plan[0] - start)[::-1])
    return {
        "suite": suite,
        "episode": episode,
        "success": bool(info["success"]),
        "arrival_time": info["arrival_time"],
        "collisions": int(info["collisions"]),
        "distance": float(info["distance"]),
        "driven": float(info["path_length"]),
        "plan_length": float(np.hypot(*np.diff(np.vstack([start, plan]), axis=0).T).sum()),
        "starts_facing_plan": bool(np.cos(heading - sc.ugv_start[2]) > 0),
    }


def summarise(rows: list[dict]) -> dict[str, Any]:
    ok = [r for r in rows if r["success"]]
    fwd = [r["success"] for r in rows if r["starts_facing_plan"]]
    back = [r["success"] for r in rows if not r["starts_facing_plan"]]
    return {
        "episodes": len(rows),
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "success_facing_plan": float(np.mean(fwd)) if fwd else None,
        "success_facing_away": float(np.mean(back)) if back else None,
        "collisions_per_episode": float(np.mean([r["collisions"] for r in rows])),
        "episodes_with_collision": float(np.mean([r["collisions"] > 0 for r in rows])),
        "mean_arrival_time_s": float(np.mean([r["arrival_time"] for r in ok])) if ok else None,
        "mean_final_distance_m": float(np.mean([r["distance"] for r in rows])),
    }


def _fmt(v: float | None, spec: str = ".2f") -> str:
    return "-" if v is None else format(v, spec)


def evaluate(model_path: Path, args: argparse.Namespace, out: Path) -> dict:
    trackers = {"rule": PathTracker, "ppo": lambda: load_tracker(f"ppo:{model_path}")}
    results: dict[str, Any] = {"time_limit": args.time_limit, "sets": {}}
    print(f"time limit {args.time_limit} s")
    print(
        "| set | tracker | success | facing plan / away | collisions/ep "
        "| eps with collision | arrival s | final dist m |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for item, (suite, episodes) in zip(args.eval, parse_sets(args.eval), strict=True):
        results["sets"][item] = {}
        for name, make in trackers.items():
            rows = [drive(make, suite, ep, args.time_limit) for ep in episodes]
            s = summarise(rows)
            results["sets"][item][name] = {"summary": s, "episodes": rows}
            print(
                f"| {item} | {name} | {s['success_rate']:.2f} | "
                f"{_fmt(s['success_facing_plan'])} / {_fmt(s['success_facing_away'])} | "
                f"{s['collisions_per_episode']:.2f} | {s['episodes_with_collision']:.2f} | "
                f"{_fmt(s['mean_arrival_time_s'], '.1f')} | {s['mean_final_distance_m']:.1f} |",
                flush=True,
            )
    (out / "eval.json").write_text(json.dumps(results, indent=1))
    return results


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=300_000, help="PPO env steps")
    ap.add_argument("--action", choices=["discrete", "continuous"], default="discrete")
    ap.add_argument("--frame-skip", type=int, default=4, help="physics steps per decision")
    ap.add_argument("--time-limit", type=float, default=60.0, help="sim seconds per episode")
    ap.add_argument("--waypoint-noise", type=float, default=0.0, help="plan noise std, m")
    ap.add_argument(
        "--train-suites",
        default="town10hd,town10hd-random",
        help="comma-separated suites; town10hd-random = 50 random pairs on Town10HD",
    )
    ap.add_argument("--train-episodes", default=None, help="indices into the suites' concatenation")
    ap.add_argument(
        "--eval",
        action="append",
        default=None,
        metavar="SUITE@RANGE",
        help="held-out set (repeatable; default town10hd@40-49 and procedural:7@0-29)",
    )
    ap.add_argument("--n-envs", type=int, default=4)
    ap.add_argument("--n-steps", type=int, default=1024, help="PPO rollout length per env")
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--ent-coef", type=float, default=0.01)
    ap.add_argument("--net", default="128,128", help="hidden layer widths")
    ap.add_argument("--subproc", action="store_true", help="one process per env")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/ugv_ppo")
    ap.add_argument("--eval-only", default=None, metavar="MODEL", help="skip training")
    args = ap.parse_args(argv)
    args.eval = args.eval or ["town10hd@40-49", "procedural:7@0-29"]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = Path(args.eval_only) if args.eval_only else train(args, out)
    print(f"model: {model}")
    evaluate(model, args, out)
    print(f"in the team: {bench_command(model)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
