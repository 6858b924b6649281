"""VLM latency in simulated time.

A request issued at sim time ``t`` is answered at once (the model sees the world as it
was at ``t``) but its reply is only *delivered* at ``t + latency``; meanwhile the agent
that asked waits and the other agent keeps acting. Modes:

- ``fixed``: ``seconds`` (3 s by default, about what the original's VLM calls took);
- ``measured``: the call's own wall-clock time (realistic, not reproducible);
- ``none``: delivered on the same step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agc_agents.vlm.stats import CallStats
from agc_agents.vlm.types import VLMClient, VLMReply
from agc_env.config import ConfigError

LATENCY_MODES = ("fixed", "measured", "none")


@dataclass(frozen=True)
class LatencyConfig:
    """How long a VLM reply takes in simulated time."""

    mode: str = "fixed"
    seconds: float = 3.0

    def __post_init__(self):
        if self.mode not in LATENCY_MODES:
            raise ConfigError(f"latency mode must be one of {LATENCY_MODES}, got {self.mode!r}")
        if self.seconds < 0:
            raise ConfigError(f"latency seconds must be >= 0, got {self.seconds}")

    def delay(self, reply: VLMReply) -> float:
        """Simulated seconds between issuing the request and receiving ``reply``."""
        if self.mode == "fixed":
            return self.seconds
        if self.mode == "measured":
            return float(reply.latency_s)
        return 0.0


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
    listed in ``calls`` (task, issue and delivery sim times, ok, error kind).
    """

    client: VLMClient
    latency: LatencyConfig = field(default_factory=LatencyConfig)
    stats: CallStats = field(default_factory=CallStats)
    calls: list[dict[str, Any]] = field(default_factory=list)
    _pending: _Pending | None = None

    def reset(self) -> None:
        self.stats = CallStats()
        self.calls = []
        self._pending = None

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
        reply = self.client.query(task, prompt, images)
        self.stats.add(reply)
        due = float(time) + self.latency.delay(reply)
        self._pending = _Pending(reply, float(time), due, context)
        self.calls.append(
            {
                "task": task,
                "issued": float(time),
                "delivered": due,
                "ok": reply.ok,
                "error": error_kind(reply),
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
