"""Policy interfaces: one agent's policy, a team's policy, and the combinator between them.

A per-agent :class:`Policy` sees that agent's observation and info (as the env returns
them) and returns its action. A :class:`TeamPolicy` does the same for all agents at once;
:class:`Team` makes one from any per-agent policies, so a user's own UAV or UGV policy
plugs in beside ours::

    team = Team({"uav": MyDronePolicy(), "ugv": Park()})
    observations, infos = env.reset(seed=0)
    team.reset(infos)
    while env.agents:
        observations, rewards, terms, truncs, infos = env.step(team.act(observations, infos))

Policies keep their own clock from ``info["time"]``; the env has no notion of decisions.
``team.reset(infos, seed=s)`` hands every policy the episode's seed as ``info["seed"]``:
policies that draw (VLM request seeds, sampled latencies) draw from it, so an episode
is fully determined by its seed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

Observation = Mapping[str, Any]
Info = Mapping[str, Any]


@runtime_checkable
class Policy(Protocol):
    """One agent's policy. ``reset`` gets the agent's reset info (episode facts, camera,
    pose frame, and ``seed``: the episode's seed, when the team was given one); the
    first ``act`` gets the reset observation."""

    def reset(self, info: Info) -> None: ...

    def act(self, observation: Observation, info: Info) -> np.ndarray: ...


@runtime_checkable
class TeamPolicy(Protocol):
    """A policy over all agents: dicts keyed by agent name in, a dict of actions out.

    ``act`` returns actions only for the agents present in ``observations`` (finished
    agents leave the env). ``episode_log`` returns a JSON-serialisable record of the
    episode so far. ``reset``'s ``seed`` is the episode's: the team's own draws come
    from it (``None``: as the team sees fit, the built-in ones draw as seed 0).
    """

    def reset(self, infos: Mapping[str, Info], seed: int | None = None) -> None: ...

    def act(
        self, observations: Mapping[str, Observation], infos: Mapping[str, Info]
    ) -> dict[str, np.ndarray]: ...

    def episode_log(self) -> dict[str, Any]: ...


class Hover:
    """A UAV that holds its position (zero velocity command)."""

    def reset(self, info: Info) -> None:
        pass

    def act(self, observation: Observation, info: Info) -> np.ndarray:
        return np.zeros(4, dtype=np.float32)


class Park:
    """A UGV that stands still with the brake on."""

    def reset(self, info: Info) -> None:
        pass

    def act(self, observation: Observation, info: Info) -> np.ndarray:
        return np.array([0.0, 0.0, 1.0], dtype=np.float32)


class FunctionPolicy:
    """A plain function ``fn(observation, info) -> action`` as a :class:`Policy`."""

    def __init__(self, fn: Callable[[Observation, Info], Any]):
        self.fn = fn

    def reset(self, info: Info) -> None:
        pass

    def act(self, observation: Observation, info: Info) -> np.ndarray:
        return self.fn(observation, info)

    def episode_log(self) -> dict[str, Any]:
        return {"policy": getattr(self.fn, "__qualname__", type(self.fn).__name__)}


def as_policy(policy: Any, agent: str = "") -> Any:
    """``policy`` as something with ``act(observation, info)``: an object that has
    ``act`` as it is (its ``reset(info)`` is optional), a plain callable wrapped in
    :class:`FunctionPolicy` (as the Gymnasium views take a teammate)."""
    if callable(getattr(policy, "act", None)):
        return policy
    if callable(policy):
        return FunctionPolicy(policy)
    who = f" for {agent!r}" if agent else ""
    raise TypeError(
        f"the policy{who} must be callable as fn(observation, info) or have an "
        f"act(observation, info) method, got {policy!r}"
    )


class Team:
    """A :class:`TeamPolicy` made of one policy per agent: a :class:`Policy`, any object
    with ``act(observation, info)`` (``reset(info)`` optional), or a plain function
    ``fn(observation, info) -> action``.

    ``episode_log`` collects each policy's ``episode_log()`` (if it has one) under the
    agent's name; ``extra_log`` adds fields of the team's own. ``active_agents`` are the
    agents not left idle (:class:`Hover` / :class:`Park`): those whose arrival counts.
    """

    def __init__(self, policies: Mapping[str, Any], name: str = "team"):
        self.policies = {agent: as_policy(p, agent) for agent, p in policies.items()}
        self.name = name
        self.active_agents = tuple(
            a for a, p in self.policies.items() if not isinstance(p, (Hover, Park))
        )

    def reset(self, infos: Mapping[str, Info], seed: int | None = None) -> None:
        for agent, policy in self.policies.items():
            reset = getattr(policy, "reset", None)
            if callable(reset):
                info = infos.get(agent, {})
                if seed is not None:
                    info = {**info, "seed": int(seed)}
                reset(info)

    def act(
        self, observations: Mapping[str, Observation], infos: Mapping[str, Info]
    ) -> dict[str, np.ndarray]:
        return {
            agent: np.asarray(self.policies[agent].act(obs, infos.get(agent, {})), np.float32)
            for agent, obs in observations.items()
            if agent in self.policies
        }

    def extra_log(self) -> dict[str, Any]:
        return {}

    def episode_log(self) -> dict[str, Any]:
        log: dict[str, Any] = {"team": self.name}
        for agent, policy in self.policies.items():
            fn = getattr(policy, "episode_log", None)
            log[agent] = fn() if callable(fn) else {"policy": type(policy).__name__}
        log.update(self.extra_log())
        return log
