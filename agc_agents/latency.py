"""VLM latency in simulated time.

A request issued at sim time ``t`` is answered at once (the model sees the world as it
was at ``t``) but its reply is only *delivered* at ``t + latency``; meanwhile the agent
that asked waits and the other agent keeps acting. Modes:

- ``sampled`` (default): a lognormal draw, median ``seconds`` (3 s) and log-space
  standard deviation ``sigma`` (0.4): ``median * exp(sigma * z)``, ``z`` standard
  normal, from the episode's seed: a run's latencies are a sample, and the same seed
  draws them again. Both numbers are parameters, not a measurement of a hosted model
  (3 s is the delay the first release fixed, equal to the decision interval);
- ``fixed``: ``seconds`` every call (the first release's default);
- ``measured``: the call's own wall-clock time (realistic, not reproducible);
- ``none``: delivered on the same step.

The draws of an agent's VLM channel come from the episode's seed (the team's
``reset(infos, seed=...)``): call ``k`` of agent ``a`` sends the request seed
:func:`call_seed` ``(seed, a, k)`` and waits a latency drawn from the stream
``latency.<a>``; neither depends on the method, so every method of a paired
comparison faces the same draws.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agc_agents.vlm.stats import CallStats
from agc_agents.vlm.types import VLMClient, VLMReply
from agc_env.config import ConfigError
from agc_env.seeding import stream, stream_key

LATENCY_MODES = ("fixed", "sampled", "measured", "none")


@dataclass(frozen=True)
class LatencyConfig:
    """How long a VLM reply takes in simulated time.

    Attributes:
        mode: ``fixed``, ``sampled``, ``measured`` or ``none`` (module docstring).
        seconds: the fixed delay; the median of the ``sampled`` one.
        sigma: the ``sampled`` delay's log-space standard deviation (0.4: the 10th-90th
            percentiles are 0.6 and 1.67 times the median). A parameter, not a
            measurement of any hosted model; ``benchmarks/vlm_latency.py`` measures it
            for ``agc-vln serve`` through litellm (docs/vlm.md).
    """

    mode: str = "sampled"
    seconds: float = 3.0
    sigma: float = 0.4

    def __post_init__(self):
        if self.mode not in LATENCY_MODES:
            raise ConfigError(f"latency mode must be one of {LATENCY_MODES}, got {self.mode!r}")
        if self.seconds < 0:
            raise ConfigError(f"latency seconds must be >= 0, got {self.seconds}")
        if self.sigma < 0:
            raise ConfigError(f"latency sigma must be >= 0, got {self.sigma}")

    def delay(self, reply: VLMReply, rng: np.random.Generator | None = None) -> float:
        """Simulated seconds between issuing the request and receiving ``reply``
        (``sampled`` draws from ``rng``, which it needs)."""
        if self.mode == "fixed":
            return self.seconds
        if self.mode == "sampled":
            if rng is None:
                raise ValueError("sampled latency needs a generator")
            return float(self.seconds * np.exp(self.sigma * rng.standard_normal()))
        if self.mode == "measured":
            return float(reply.latency_s)
        return 0.0


def call_seed(seed: int | None, agent: str, index: int) -> int:
    """The request seed of call ``index`` of ``agent``'s VLM in an episode of ``seed``
    (``None`` draws as 0): a stable 31-bit number, independent across agents and calls."""
    ss = np.random.SeedSequence(
        entropy=0 if seed is None else int(seed),
        spawn_key=(stream_key(f"vlm.{agent}"), int(index)),
    )
    return int(ss.generate_state(1, np.uint32)[0] & 0x7FFFFFFF)


def error_kind(reply: VLMReply) -> str | None:
    """The failure kind of a reply (``None`` if it is usable), as CallStats counts it."""
    if reply.ok:
        return None
    return reply.error.kind if reply.error is not None else "no_parse"


@dataclass
class _Pending:
    reply: VLMReply
    issued: float
    due: float
    context: Any


@dataclass
class DelayedVLM:
    """One agent's VLM seen through simulated latency; at most one request in flight.

    Every reply is counted in ``stats`` (a :class:`~agc_agents.vlm.stats.CallStats`) and
    listed in ``calls`` (task, issue and delivery sim times, ok, error kind, the request
    seed). ``agent`` names the channel's draws (request seeds and latencies, see the
    module docstring); :meth:`reset` takes the episode's seed.
    """

    client: VLMClient
    latency: LatencyConfig = field(default_factory=LatencyConfig)
    agent: str = "agent"
    stats: CallStats = field(default_factory=CallStats)
    calls: list[dict[str, Any]] = field(default_factory=list)
    _pending: _Pending | None = None
    _seed: int | None = None
    _latency_rng: np.random.Generator | None = None

    def __post_init__(self):
        self._latency_rng = stream(0, f"latency.{self.agent}")

    def reset(self, seed: int | None = None) -> None:
        """Forget the episode; draw the next one's requests and latencies from ``seed``
        (``None`` draws as 0)."""
        self.stats = CallStats()
        self.calls = []
        self._pending = None
        self._seed = None if seed is None else int(seed)
        self._latency_rng = stream(0 if seed is None else int(seed), f"latency.{self.agent}")

    @property
    def busy(self) -> bool:
        return self._pending is not None

    def submit(
        self, time: float, task: str, prompt: str, images: list[np.ndarray], context: Any = None
    ) -> None:
        """Ask now; the reply is delivered by :meth:`poll` from ``time + latency`` on.

        ``context`` comes back with the reply (e.g. the pose the image was taken at).
        """
        if self._pending is not None:
            raise RuntimeError("a VLM request is already in flight")
        seed = call_seed(self._seed, self.agent, len(self.calls))
        reply = self.client.query(task, prompt, images, seed=seed)
        self.stats.add(reply)
        due = float(time) + self.latency.delay(reply, self._latency_rng)
        self._pending = _Pending(reply, float(time), due, context)
        self.calls.append(
            {
                "task": task,
                "issued": float(time),
                "delivered": due,
                "ok": reply.ok,
                "error": error_kind(reply),
                "seed": seed,
            }
        )

    def poll(self, time: float) -> tuple[VLMReply, Any] | None:
        """The pending ``(reply, context)`` once ``time`` has reached its delivery time."""
        p = self._pending
        if p is None or float(time) + 1e-9 < p.due:
            return None
        self._pending = None
        return p.reply, p.context

    def log(self) -> dict[str, Any]:
        return {"stats": self.stats.to_dict(), "calls": list(self.calls)}
