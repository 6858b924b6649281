"""Learned path trackers: a stable-baselines3 policy trained on ``UGVNav-v0`` driving the car.

:class:`LearnedPathTracker` has :class:`agc_agents.ugv.PathTracker`'s interface
(``start(waypoints, t)``, ``update(t, pose)`` every step, ``stop()``, ``active``,
``events``), so the AGC-VLN UGV can follow its planned paths with it. It sees exactly what
the policy saw in training (:func:`agc_env.gym.path_features` over the path resampled
every ``waypoint_spacing`` metres) and decides every ``frame_skip * dt`` seconds.

:func:`load_tracker` resolves a tracker spec: ``"rule"`` (the rule-based
:class:`PathTracker`) or ``"ppo:PATH"`` (an SB3 PPO ``.zip``; the model is loaded once
per process and shared). :func:`save_tracker` saves a model with the settings of the env
it was trained on, so the file alone is enough to drive.

Needs the ``rl`` extra (stable-baselines3 and torch).
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agc_agents.ugv import BRAKE, Control, PathTracker
from agc_env.gym import (
    PathProgress,
    path_feature_size,
    path_features,
    resample_path,
    ugv_primitive,
)

SPEC_ATTR = "agc_tracker_spec"
"""Attribute of the SB3 model that :func:`save_tracker` stores the :class:`TrackerSpec` in."""


@dataclass(frozen=True)
class TrackerSpec:
    """What a learned tracker must reproduce from its training env (``UGVNavEnv``).

    Attributes:
        action_mode: ``"discrete"`` or ``"continuous"``.
        lookahead: waypoints in the observation (K).
        waypoint_spacing: metres between resampled waypoints.
        reach_radius: a waypoint is reached within this many metres.
        tick: seconds between decisions (``frame_skip * dt``).
        discrete_throttle: the discrete primitives' throttle.
        waypoint_timeout: a waypoint not reached within this many seconds is skipped
            (the rule-based tracker's safety net, so a stuck policy still hands control
            back to the planner).
    """

    action_mode: str = "discrete"
    lookahead: int = 5
    waypoint_spacing: float = 5.0
    reach_radius: float = 2.5
    tick: float = 0.1
    discrete_throttle: float = 0.5
    waypoint_timeout: float = 15.0

    @classmethod
    def from_env(cls, env: Any, **changes: Any) -> TrackerSpec:
        """The spec of a (possibly wrapped) ``UGVNavEnv`` in vector observation mode."""
        e = env.unwrapped
        if getattr(e, "obs_mode", None) != "vector":
            raise ValueError("a learned tracker needs a UGVNavEnv with obs_mode='vector'")
        values = {
            "action_mode": e.action_mode,
            "lookahead": e.lookahead,
            "waypoint_spacing": e.waypoint_spacing,
            "reach_radius": e.reach_radius,
            "tick": e.decision_dt,
            "discrete_throttle": e.discrete_throttle,
        }
        return cls(**{**values, **changes})


def save_tracker(model: Any, path: str | Path, env: Any) -> Path:
    """Save SB3 ``model`` to ``path`` with the :class:`TrackerSpec` of ``env``; returns
    the file written (SB3 appends ``.zip`` if missing)."""
    setattr(model, SPEC_ATTR, asdict(TrackerSpec.from_env(env)))
    model.save(str(path))
    p = Path(path)
    return p if p.suffix == ".zip" else p.with_name(p.name + ".zip")


class LearnedPathTracker:
    """Follows world waypoints with a learned policy; PathTracker's interface.

    Args:
        model: anything with SB3's ``predict(observation, deterministic=True)``.
        spec: the training env's settings (default: read from ``model``, else defaults
            checked against the model's spaces).
    """

    def __init__(self, model: Any, spec: TrackerSpec | None = None):
        self.model = model
        if spec is None:
            stored = getattr(model, SPEC_ATTR, None)
            spec = TrackerSpec(**stored) if stored else TrackerSpec()
        self.spec = spec
        self._check_spaces()
        self.events: list[dict[str, Any]] = []
        self._waypoints = np.zeros((0, 2))
        self._progress: PathProgress | None = None
        self._active = False

    def _check_spaces(self) -> None:
        obs = getattr(self.model, "observation_space", None)
        act = getattr(self.model, "action_space", None)
        want = path_feature_size(self.spec.lookahead)
        if obs is not None and tuple(obs.shape) != (want,):
            raise ValueError(
                f"model observes {tuple(obs.shape)}, the spec (lookahead "
                f"{self.spec.lookahead}) gives ({want},)"
            )
        if act is not None:
            discrete = not hasattr(act, "low")
            if discrete != (self.spec.action_mode == "discrete"):
                raise ValueError(f"model's action space {act} is not {self.spec.action_mode}")

    @property
    def active(self) -> bool:
        return self._active

    def start(self, waypoints, t: float) -> None:
        """Follow ``waypoints`` (N, 2), world frame, from the car's next pose."""
        self._waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        self._active = len(self._waypoints) > 0
        self._progress = None
        self._next_tick = t
        self._last: Control = BRAKE

    def stop(self) -> None:
        self._active = False

    def update(self, t: float, pose) -> Control:
        """The control for this step; ``pose`` is the car's world 8-vector."""
        if not self._active:
            return BRAKE
        if t + 1e-9 < self._next_tick:
            return self._last
        self._next_tick = t + self.spec.tick
        pose = np.asarray(pose, dtype=float)
        s = self.spec
        if self._progress is None:
            path = np.vstack([pose[:2], self._waypoints])
            self._progress = PathProgress(
                resample_path(path, s.waypoint_spacing), pose[:2], s.reach_radius
            )
            self._wp_start = t
        progress = self._progress
        index = progress.index
        reached = progress.update(pose[:2])
        for i in range(index, index + reached):
            self.events.append({"time": t, "event": "reached", "waypoint": i})
        if reached:
            self._wp_start = t
        elif t - self._wp_start > s.waypoint_timeout:
            self.events.append({"time": t, "event": "timeout", "waypoint": progress.index})
            progress.skip()
            self._wp_start = t
        if progress.done:
            self._active = False
            self._last = BRAKE
            return BRAKE
        obs = path_features(pose, progress, s.lookahead)
        action, _ = self.model.predict(obs, deterministic=True)
        if s.action_mode == "discrete":
            pedals = ugv_primitive(int(np.asarray(action).reshape(-1)[0]), s.discrete_throttle)
        else:
            a = np.clip(np.asarray(action, dtype=float).reshape(3), -1.0, 1.0)
            pedals = np.array([a[0], a[1], max(0.0, a[2])])
        self._last = (float(pedals[0]), float(pedals[1]), float(pedals[2]))
        return self._last


@functools.lru_cache(maxsize=8)
def _load_ppo(path: str):
    from stable_baselines3 import PPO

    return PPO.load(path, device="cpu")


def load_tracker(spec: str) -> PathTracker | LearnedPathTracker:
    """A new tracker from a spec string: ``"rule"`` or ``"ppo:PATH"`` (see module doc)."""
    kind, _, arg = str(spec).partition(":")
    kind = kind.strip().lower()
    if kind == "rule" and not arg:
        return PathTracker()
    if kind == "ppo" and arg:
        path = Path(arg).expanduser()
        if not path.is_file() and path.with_name(path.name + ".zip").is_file():
            path = path.with_name(path.name + ".zip")
        if not path.is_file():
            raise FileNotFoundError(f"no PPO model at {arg!r}")
        return LearnedPathTracker(_load_ppo(str(path.resolve())))
    raise ValueError(f"unknown tracker spec {spec!r}: use 'rule' or 'ppo:PATH'")
