"""Call statistics: calls, failures by kind, tokens, cost and latency, per agent.

:class:`CallStats` accumulates replies; :class:`StatsByAgent` keeps one per agent name;
:class:`RecordingClient` wraps any client and records every reply it returns. Also the
token estimate used where no provider counts tokens (the offline responder and server).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agc_agents.vlm.types import VLMClient, VLMReply, inner_cache_params


def estimate_image_tokens(width: int, height: int) -> int:
    """Tokens an image would cost at a typical provider: 85 + 170 per 512 px tile of the
    image scaled to fit 2048 px and then its short side to 768 px (OpenAI's high detail)."""
    w, h = float(width), float(height)
    s = min(1.0, 2048.0 / max(w, h))
    w, h = w * s, h * s
    s = min(1.0, 768.0 / min(w, h))
    w, h = w * s, h * s
    return 85 + 170 * math.ceil(w / 512) * math.ceil(h / 512)


def estimate_text_tokens(text: str) -> int:
    """About four characters per token."""
    return math.ceil(len(text) / 4)


def estimate_prompt_tokens(prompt: str, images: list[np.ndarray]) -> int:
    """Estimated prompt tokens of a text plus images."""
    return estimate_text_tokens(prompt) + sum(
        estimate_image_tokens(im.shape[1], im.shape[0]) for im in images
    )


@dataclass
class CallStats:
    """Accumulated over the replies :meth:`add`-ed.

    ``latency_s`` sums the replies' wall-clock latencies (cache hits count 0);
    ``failures`` counts by error kind; ``cached`` counts cache hits.
    """

    calls: int = 0
    ok: int = 0
    cached: int = 0
    failures: dict[str, int] = field(default_factory=dict)
    by_task: dict[str, int] = field(default_factory=dict)
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost_usd: float = 0.0
    latency_s: float = 0.0
    latency_max_s: float = 0.0

    def add(self, reply: VLMReply) -> None:
        """Count one reply."""
        self.calls += 1
        self.by_task[reply.task] = self.by_task.get(reply.task, 0) + 1
        if reply.ok:
            self.ok += 1
        else:
            kind = reply.error.kind if reply.error is not None else "no_parse"
            self.failures[kind] = self.failures.get(kind, 0) + 1
        self.cached += int(reply.cached)
        self.prompt_tokens += int(reply.prompt_tokens)
        self.completion_tokens += int(reply.completion_tokens)
        self.cost_usd += float(reply.cost_usd)
        self.latency_s += float(reply.latency_s)
        self.latency_max_s = max(self.latency_max_s, float(reply.latency_s))

    def merge(self, other: CallStats) -> CallStats:
        """A new CallStats holding both."""
        out = CallStats.from_dict(self.to_dict())
        out.calls += other.calls
        out.ok += other.ok
        out.cached += other.cached
        for src, dst in ((other.failures, out.failures), (other.by_task, out.by_task)):
            for k, v in src.items():
                dst[k] = dst.get(k, 0) + v
        out.prompt_tokens += other.prompt_tokens
        out.completion_tokens += other.completion_tokens
        out.cost_usd += other.cost_usd
        out.latency_s += other.latency_s
        out.latency_max_s = max(out.latency_max_s, other.latency_max_s)
        return out

    @property
    def failed(self) -> int:
        return self.calls - self.ok

    @property
    def latency_mean_s(self) -> float:
        return self.latency_s / self.calls if self.calls else 0.0

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (includes ``failed`` and ``latency_mean_s``)."""
        return {
            "calls": self.calls,
            "ok": self.ok,
            "failed": self.failed,
            "cached": self.cached,
            "failures": dict(sorted(self.failures.items())),
            "by_task": dict(sorted(self.by_task.items())),
            "prompt_tokens": self.prompt_tokens,
            "completion_tokens": self.completion_tokens,
            "cost_usd": self.cost_usd,
            "latency_s": self.latency_s,
            "latency_mean_s": self.latency_mean_s,
            "latency_max_s": self.latency_max_s,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CallStats:
        """Inverse of :meth:`to_dict` (derived fields are ignored)."""
        return cls(
            calls=int(d.get("calls", 0)),
            ok=int(d.get("ok", 0)),
            cached=int(d.get("cached", 0)),
            failures={str(k): int(v) for k, v in d.get("failures", {}).items()},
            by_task={str(k): int(v) for k, v in d.get("by_task", {}).items()},
            prompt_tokens=int(d.get("prompt_tokens", 0)),
            completion_tokens=int(d.get("completion_tokens", 0)),
            cost_usd=float(d.get("cost_usd", 0.0)),
            latency_s=float(d.get("latency_s", 0.0)),
            latency_max_s=float(d.get("latency_max_s", 0.0)),
        )


@dataclass
class StatsByAgent:
    """One :class:`CallStats` per agent name (``"uav"``, ``"ugv"``, ...)."""

    agents: dict[str, CallStats] = field(default_factory=dict)

    def record(self, agent: str, reply: VLMReply) -> None:
        self.agents.setdefault(agent, CallStats()).add(reply)

    def get(self, agent: str) -> CallStats:
        return self.agents.setdefault(agent, CallStats())

    def total(self) -> CallStats:
        out = CallStats()
        for s in self.agents.values():
            out = out.merge(s)
        return out

    def merge(self, other: StatsByAgent) -> StatsByAgent:
        out = StatsByAgent({k: CallStats.from_dict(v.to_dict()) for k, v in self.agents.items()})
        for k, v in other.agents.items():
            out.agents[k] = out.agents[k].merge(v) if k in out.agents else v.merge(CallStats())
        return out

    def to_dict(self) -> dict[str, Any]:
        """``{agent: CallStats.to_dict(), ..., "total": ...}``."""
        d = {k: v.to_dict() for k, v in sorted(self.agents.items())}
        d["total"] = self.total().to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> StatsByAgent:
        return cls({k: CallStats.from_dict(v) for k, v in d.items() if k != "total"})


class RecordingClient:
    """Wraps a client; every reply is added to ``stats`` (a :class:`CallStats`)."""

    def __init__(self, inner: VLMClient, stats: CallStats | None = None):
        self.inner = inner
        self.model = inner.model
        self.stats = stats if stats is not None else CallStats()

    def cache_params(self) -> dict[str, Any]:
        """The inner client's cache parameters (so a cache around this one keys alike)."""
        return inner_cache_params(self.inner)

    def query(
        self, task: str, prompt: str, images: list[np.ndarray], seed: int | None = None
    ) -> VLMReply:
        reply = self.inner.query(task, prompt, images, seed=seed)
        self.stats.add(reply)
        return reply
