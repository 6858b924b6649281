"""Records round-trip through JSON lines; torn lines and duplicates are handled."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agc_agents.bench.records import (
    CorruptRecordWarning,
    EpisodeRecord,
    RecordWriter,
    RunDir,
    iter_records,
    jsonable,
    read_records,
)


def test_round_trip(tmp_path, paper_like_records):
    r = paper_like_records[0]
    r.localisations = [{"time": 3.0, "world_xy": [1.5, -2.0], "pixel": [640, 480]}]
    back = EpisodeRecord.from_json(r.to_json())
    assert back == r
    assert back.key == ("agc-vln", "town10hd", 0, 0)


def test_non_finite_become_null_and_back():
    r = EpisodeRecord(method="m", suite="s", episode=0, run=0, seed=0)
    from agc_agents.bench.records import AgentOutcome

    r.agents = {"uav": AgentOutcome(), "ugv": AgentOutcome(final_distance=float("nan"))}
    d = json.loads(r.to_json())
    assert d["agents"]["uav"]["final_distance"] is None
    back = EpisodeRecord.from_json(r.to_json())
    assert math.isinf(back.agents["uav"].final_distance)


def test_jsonable_numpy():
    out = jsonable({"a": np.float32(1.5), "b": np.arange(3), "c": np.bool_(True), 4: (1, 2)})
    assert out == {"a": 1.5, "b": [0, 1, 2], "c": True, "4": [1, 2]}
    json.dumps(out)


def test_writer_repairs_torn_tail(tmp_path, paper_like_records):
    path = tmp_path / "episodes.jsonl"
    with RecordWriter(path) as w:
        w.write(paper_like_records[0])
    with path.open("a") as f:  # a kill in the middle of a write
        f.write(paper_like_records[1].to_json()[:40])
    assert [r.episode for r in iter_records(path)] == [0]
    with RecordWriter(path) as w:
        w.write(paper_like_records[2])
    assert [r.episode for r in iter_records(path)] == [0, 2]
    assert path.read_text().count("\n") == 2


def test_latest_prefers_ok_over_error(tmp_path, make_record):
    path = tmp_path / "episodes.jsonl"
    with RecordWriter(path) as w:
        w.write(make_record(episode=0, status="error", error="boom"))
        w.write(make_record(episode=0))
        w.write(make_record(episode=1))
        w.write(make_record(episode=0, status="error", error="later boom"))
    recs = read_records(path)
    assert [(r.episode, r.status) for r in recs] == [(0, "ok"), (1, "ok")]


def test_rundir_refuses_other_protocol(tmp_path):
    rd = RunDir(tmp_path / "run")
    rd.open({"protocol": {"seed": 0}, "methods": ["a"]}, protocol_keys=("protocol",))
    rd.open({"protocol": {"seed": 0}, "methods": ["b"]}, protocol_keys=("protocol",))
    assert rd.read_config()["methods"] == ["a", "b"]
    with pytest.raises(ValueError, match="another protocol"):
        rd.open({"protocol": {"seed": 1}, "methods": ["a"]}, protocol_keys=("protocol",))


@pytest.mark.parametrize(
    "garbage",
    ["{not json", "[1, 2, 3]", '{"method": "m"}', '{"method": "m", "suite": "s", "episode": "x"}'],
)
def test_a_garbage_line_is_named_and_skipped(tmp_path, paper_like_records, garbage):
    path = tmp_path / "episodes.jsonl"
    with RecordWriter(path) as w:
        for r in paper_like_records[:2]:
            w.write(r)
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], garbage, lines[1]]) + "\n")
    with pytest.warns(CorruptRecordWarning, match=rf"{path}:2: not an episode record"):
        got = list(iter_records(path))
    assert [r.episode for r in got] == [0, 1]
