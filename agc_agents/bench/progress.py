"""The progress display: episodes done, joint success so far, time left.

On a terminal: a tqdm bar (or, without tqdm, one rewritten line). Anywhere else (a log
file, a pipe, CI): whole lines, one every ``every`` episodes (default about 20 per run)
and at least one a minute, so logs get no carriage-return floods. Wall-clock time is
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
    ``enabled=False`` shows nothing (the counts are still kept). ``use_tqdm``: None uses
    tqdm when ``stream`` is a terminal and tqdm is installed. ``every``: episodes per line
    when not on a terminal (None: ``total // 20``, at least 1).
    """

    def __init__(
        self,
        total: int,
        desc: str = "episodes",
        enabled: bool = True,
        stream: TextIO | None = None,
        use_tqdm: bool | None = None,
        every: int | None = None,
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
        self._last = time.monotonic()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = max(1, int(every)) if every else max(1, total // 20)
        if use_tqdm is None:
            use_tqdm = self.tty
        if enabled and use_tqdm:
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
        if self.tty and (now - self._last >= 0.5 or self.done == self.total):
            self._last = now
            self.stream.write("\r" + self.line() + "\x1b[K")
            self.stream.flush()
        elif not self.tty and (
            self.done == self.total or self.done % self.every == 0 or now - self._last >= 60.0
        ):
            self._last = now
            self.stream.write(self.line() + "\n")
            self.stream.flush()

    def write(self, text: str) -> None:
        """A message on its own line, without breaking the bar (shown even when disabled)."""
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
            return
        if self.tty and self.enabled and self.done:
            text = "\r\x1b[K" + text
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        elif self.enabled and self.done and self.tty:
            self.stream.write("\n")
            self.stream.flush()
