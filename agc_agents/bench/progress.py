"""The progress display: episodes done, joint success so far, time left.

Uses tqdm when it is installed, else a single rewritten stderr line. Wall-clock time is
used here only, for the display; it never reaches a record.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from agc_agents.bench.metrics import joint_success
from agc_agents.bench.records import EpisodeRecord


def _fmt_eta(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "?"
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """Counts finished episodes and their joint success; ``update(record)`` per episode.

    ``total`` is the number of episodes this invocation runs (resumed ones excluded).
    ``enabled=False`` shows nothing (the counts are still kept).
    """

    def __init__(
        self,
        total: int,
        desc: str = "episodes",
        enabled: bool = True,
        stream: TextIO | None = None,
        use_tqdm: bool | None = None,
    ):
        self.total = total
        self.done = 0
        self.successes = 0
        self.errors = 0
        self.desc = desc
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self._t0 = time.monotonic()
        self._bar = None
        self._last = 0.0
        if enabled and use_tqdm is not False:
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            if tqdm is not None:
                self._bar = tqdm(
                    total=total,
                    desc=desc,
                    file=self.stream,
                    unit="ep",
                    dynamic_ncols=True,
                    smoothing=0.1,
                )

    @property
    def joint_rate(self) -> float | None:
        ok = self.done - self.errors
        return self.successes / ok if ok else None

    def eta(self) -> float:
        if self.done == 0:
            return float("inf")
        rate = self.done / max(time.monotonic() - self._t0, 1e-9)
        return (self.total - self.done) / rate

    def line(self) -> str:
        sr = self.joint_rate
        parts = [
            f"{self.desc}: {self.done}/{self.total}",
            f"SR_joint {100 * sr:.1f}%" if sr is not None else "SR_joint -",
            f"ETA {_fmt_eta(self.eta())}",
        ]
        if self.errors:
            parts.append(f"errors {self.errors}")
        return "  ".join(parts)

    def update(self, record: EpisodeRecord) -> None:
        self.done += 1
        if not record.ok:
            self.errors += 1
        elif joint_success(record):
            self.successes += 1
        if not self.enabled:
            return
        if self._bar is not None:
            sr = self.joint_rate
            post = {"SR_joint": f"{100 * sr:.0f}%" if sr is not None else "-"}
            if self.errors:
                post["errors"] = self.errors
            self._bar.set_postfix(post, refresh=False)
            self._bar.update(1)
            return
        now = time.monotonic()
        tty = getattr(self.stream, "isatty", lambda: False)()
        if tty and (now - self._last >= 0.5 or self.done == self.total):
            self._last = now
            self.stream.write("\r" + self.line() + "\x1b[K")
            self.stream.flush()
        elif not tty and (
            self.done == self.total
            or self.done % max(1, self.total // 10) == 0
            or now - self._last >= 30.0
        ):
            # a log file gets whole lines, about ten per run
            self._last = now
            self.stream.write(self.line() + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        elif self.enabled and self.done and getattr(self.stream, "isatty", lambda: False)():
            self.stream.write("\n")
            self.stream.flush()
