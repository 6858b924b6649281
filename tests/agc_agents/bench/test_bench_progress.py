"""The progress line without tqdm: episodes done, joint success so far, time left."""

from __future__ import annotations

import io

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
