"""The plumbing both Gymnasium views share: one agent of the ParallelEnv learns, the other
is a teammate callable; scenario choice, frame skip, rendering and action checks."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from agc_env.actions import box_action, discrete_action
from agc_env.config import EnvConfig, apply_changes
from agc_env.episodes import Episodes, EpisodeSelection, scenario_option

if TYPE_CHECKING:
    from agc_env.env import AirGroundEnv
    from agc_env.scenario import Scenario
    from agc_env.simulation import Simulation


def _image_size(size) -> tuple[int, int]:
    w, h = (size, size) if np.isscalar(size) else tuple(size)
    w, h = int(w), int(h)
    if w < 36 or h < 36:
        raise ValueError(f"image_size must be at least 36x36 (CNN policies), got {w}x{h}")
    return w, h


def _resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    if image.shape[1] == size[0] and image.shape[0] == size[1]:
        return np.array(image, dtype=np.uint8, copy=True)
    import cv2

    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def _stackable(info: dict[str, Any]) -> dict[str, Any]:
    """The env's info made safe for Gymnasium's vector envs, which stack each key across
    sub-envs with the first one's type: ``arrival_time`` is -1.0 (not None) until arrival
    (not NaN either, which would never compare equal in determinism checks)."""
    if info.get("arrival_time", 0.0) is None:
        info = {**info, "arrival_time": -1.0}
    return info


class Teammate:
    """Adapts a teammate to ``(observation, info) -> action``: a plain callable, or an
    object with ``act(observation, info)`` (and optional ``reset(info)``)."""

    def __init__(self, fn: Any):
        self.fn = fn
        act = getattr(fn, "act", None)
        self._act = act if callable(act) else fn
        if not callable(self._act):
            raise TypeError(f"teammate must be callable or have an act() method, got {fn!r}")

    def reset(self, info) -> None:
        reset = getattr(self.fn, "reset", None)
        if callable(reset):
            reset(info)

    def __call__(self, observation, info):
        return self._act(observation, info)


class AirGroundView(gymnasium.Env, EzPickle):
    """One agent of :class:`AirGroundEnv` learned, the other a teammate (see subclasses).

    Subclasses set ``AGENT`` / ``OTHER`` and their actions (``CONTINUOUS_DIM``, the
    ``DISCRETE`` names), build ``observation_space`` and implement the hooks below;
    ``reset`` starts with :meth:`_reset_world` and ``step`` with :meth:`_command` and
    :meth:`_advance`.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}
    AGENT = ""
    OTHER = ""
    CONTINUOUS_DIM = 0
    DISCRETE: tuple[str, ...] = ()

    def __init__(
        self,
        *,
        suite: str | Sequence[str],
        episodes: Episodes,
        action_mode: str,
        image_size: int | tuple[int, int],
        frame_skip: int,
        time_limit: float | None,
        teammate,
        render_mode: str | None,
        config: EnvConfig | dict | None,
        config_overrides: dict[str, Any] | None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None,"
                f" got {render_mode!r}"
            )
        if action_mode not in ("continuous", "discrete"):
            raise ValueError(f"action_mode must be 'continuous' or 'discrete', got {action_mode!r}")
        if int(frame_skip) < 1:
            raise ValueError(f"frame_skip must be >= 1, got {frame_skip}")
        self.action_mode = action_mode
        self.action_space = (
            spaces.Box(-1.0, 1.0, (self.CONTINUOUS_DIM,), np.float32)
            if action_mode == "continuous"
            else spaces.Discrete(len(self.DISCRETE))
        )
        self.image_size = _image_size(image_size)
        self.frame_skip = int(frame_skip)
        self.render_mode = render_mode
        self.selection = EpisodeSelection(suite, episodes)
        base = config if isinstance(config, EnvConfig) else EnvConfig.from_dict(config or {})
        overrides = dict(config_overrides or {})
        dt = apply_changes(base, overrides).dt
        # The view's episode is the learned agent's: the env must not end it early when the
        # teammate arrives first, and it ends at the view's own time limit. The user's
        # overrides come last, so they can switch a camera back on.
        changes: dict[str, Any] = {
            "termination": "both",
            **self._camera_changes(1.0 / (dt * self.frame_skip), teammate is not None),
        }
        if time_limit is not None:
            changes["time_budget"] = float(time_limit)
        self.config = apply_changes(apply_changes(base, changes), overrides)
        self.decision_dt = self.config.dt * self.frame_skip
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.decision_dt}
        self.teammate = Teammate(teammate) if teammate is not None else None
        self._env: AirGroundEnv = self._make_env(self.selection.scenarios[0])
        self._obs: dict[str, Any] = {}
        self._infos: dict[str, Any] = {}
        self._needs_reset = True
        self._collisions = 0
        self._rewarded_arrival = False

    @property
    def scenarios(self) -> list[Scenario]:
        """The scenarios ``episodes`` selects (a reset draws one of them)."""
        return self.selection.scenarios

    def _make_env(self, scenario: Scenario) -> AirGroundEnv:
        from agc_env.env import AirGroundEnv

        return AirGroundEnv(scenario=scenario, config=self.config, render_mode=self.render_mode)

    @property
    def sim(self) -> Simulation:
        """The underlying :class:`agc_env.simulation.Simulation` (ground truth)."""
        return self._env.sim

    # -- hooks ----------------------------------------------------------------------------

    def _camera_changes(self, decision_hz: float, has_teammate: bool) -> dict[str, Any]:
        """Camera config changes (dotted keys) this view needs; rendering costs, so a
        camera nobody looks at is switched off."""
        raise NotImplementedError

    def _idle_action(self) -> np.ndarray:
        """The teammate's action when there is none (or it returns None)."""
        raise NotImplementedError

    def _discrete_command(self, index: int) -> np.ndarray:
        """The env action of discrete action ``index``."""
        raise NotImplementedError

    def _continuous_command(self, action: np.ndarray) -> np.ndarray:
        """The env action of a continuous action (already checked and clipped to [-1, 1])."""
        return action

    # -- shared steps ---------------------------------------------------------------------

    def _reset_world(self, seed: int | None, options: dict | None) -> dict[str, Any]:
        """Reset Gymnasium's rng, pick a scenario and reset the env; the agent's reset info.

        The scenario: ``options["scenario"]``, else pool index ``options["episode"]``,
        else one of ``episodes`` drawn with the seeded rng."""
        super().reset(seed=seed)
        options = options or {}
        scenario = scenario_option(options)
        if scenario is None and "episode" in options:
            scenario = self.selection.scenario(options["episode"])
        elif scenario is None:
            indices = self.selection.indices
            scenario = self.selection.pool[indices[int(self.np_random.integers(len(indices)))]]
        sim_seed = int(self.np_random.integers(2**31 - 1))
        opts = {"scenario": scenario} if scenario is not self._env.scenario else None
        self._obs, self._infos = self._env.reset(seed=sim_seed, options=opts)
        self._needs_reset = False
        self._collisions = 0
        self._rewarded_arrival = False
        if self.teammate is not None:
            self.teammate.reset(self._infos[self.OTHER])
        return self._infos[self.AGENT]

    def _command(self, action: Any) -> np.ndarray:
        """The env action of the agent's ``action``, checked against ``action_space``."""
        if self._needs_reset:
            raise RuntimeError("step() called before reset(): call reset() first")
        if isinstance(self.action_space, spaces.Discrete):
            return self._discrete_command(discrete_action(action, self.action_space, "action"))
        a = box_action(action, self.action_space, "action")
        return self._continuous_command(np.clip(a, -1.0, 1.0))

    def _advance(self, command: np.ndarray) -> Any:
        """Hold the agent's env action for ``frame_skip`` physics steps; returns what the
        teammate returned this decision (or None)."""
        published = None
        if self.teammate is not None:
            published = self.teammate(self._obs[self.OTHER], self._infos[self.OTHER])
            mate = published.get("action") if isinstance(published, dict) else published
            mate = self._idle_action() if mate is None else np.asarray(mate, dtype=float)
        else:
            mate = self._idle_action()
        for _ in range(self.frame_skip):
            obs, _, terms, truncs, infos = self._env.step({self.AGENT: command, self.OTHER: mate})
            self._obs, self._infos = obs, infos
            if terms[self.AGENT] or truncs[self.AGENT] or self._stop_early():
                break
        return published

    def _new_collisions(self) -> int:
        """Collision events of the agent since the last call (or the reset)."""
        n, _ = self.sim.collisions(self.AGENT)
        new, self._collisions = n - self._collisions, n
        return new

    def _arrival_bonus(self, bonus: float) -> float:
        """``bonus`` on the first decision the agent has arrived, else 0."""
        if self._rewarded_arrival or not self.sim.success(self.AGENT):
            return 0.0
        self._rewarded_arrival = True
        return bonus

    def _stop_early(self) -> bool:
        return self.sim.success(self.AGENT)

    def _out_of_time(self) -> bool:
        return self.sim.time >= self.sim.time_budget - 1e-9

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The ParallelEnv's frame (overview and both cameras): an array in
        ``"rgb_array"`` mode; in ``"human"`` mode every physics step is shown in a window
        as it runs, and this returns None. ``mode`` overrides ``render_mode`` for one call."""
        return self._env.render(mode)

    def close(self) -> None:
        self._env.close()
