"""The progress line without tqdm: episodes done, joint success so far, time left."""

from __future__ import annotations

import io

import pytest

from agc_agents.bench.progress import Progress


def test_plain_progress_lines(paper_like_records, make_record):
    stream = io.StringIO()
    p = Progress(5, stream=stream, use_tqdm=False)
    for r in paper_like_records:  # joint successes: yes, yes, no, yes
        p.update(r)
    p.update(make_record(episode=9, status="error", error="x"))
    p.close()
    assert p.done == 5 and p.successes == 3 and p.errors == 1
    assert p.joint_rate == 0.75
    last = stream.getvalue().strip().splitlines()[-1]
    assert last.startswith("episodes: 5/5  SR_joint 75.0%  ETA 00:00")
    assert last.endswith("errors 1")


def test_tqdm_progress(paper_like_records):
    stream = io.StringIO()
    p = Progress(4, stream=stream, use_tqdm=None)
    for r in paper_like_records:
        p.update(r)
    p.close()
    assert p.done == 4
    assert "4/4" in stream.getvalue()


class Pipe(io.StringIO):
    def isatty(self):
        return False


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_piped_progress_is_whole_lines_every_n_episodes(make_record):
    stream = Pipe()
    p = Progress(40, stream=stream, every=10)  # use_tqdm=None: tqdm only on a terminal
    assert p._bar is None
    for i in range(40):
        p.update(make_record(episode=i))
    p.close()
    text = stream.getvalue()
    assert "\r" not in text and "\x1b" not in text
    assert [line.split()[1] for line in text.splitlines()] == ["10/40", "20/40", "30/40", "40/40"]


def test_terminal_gets_a_bar(make_record):
    pytest.importorskip("tqdm")
    stream = Terminal()
    p = Progress(3, stream=stream)
    assert p._bar is not None
    for i in range(3):
        p.update(make_record(episode=i))
    p.write("warning: something")
    p.close()
    assert "3/3" in stream.getvalue() and "warning: something" in stream.getvalue()
