"""Call statistics."""

from agc_agents.vlm import CallStats, OfflineVLM, RecordingClient, StatsByAgent, VLMReply
from agc_agents.vlm.types import NoJSON, Timeout


def _replies():
    return [
        VLMReply(
            "locate",
            parsed={"point": [1, 2], "height": 0},
            latency_s=0.5,
            prompt_tokens=100,
            completion_tokens=10,
            cost_usd=0.01,
        ),
        VLMReply("locate", error=Timeout("t"), latency_s=2.0),
        VLMReply(
            "plan_path",
            error=NoJSON("n", "x"),
            latency_s=1.0,
            prompt_tokens=50,
            completion_tokens=5,
            cost_usd=0.02,
            cached=True,
        ),
    ]


def test_accumulates_and_roundtrips():
    s = CallStats()
    for r in _replies():
        s.add(r)
    d = s.to_dict()
    assert d["calls"] == 3 and d["ok"] == 1 and d["failed"] == 2 and d["cached"] == 1
    assert d["failures"] == {"no_json": 1, "timeout": 1}
    assert d["by_task"] == {"locate": 2, "plan_path": 1}
    assert (d["prompt_tokens"], d["completion_tokens"]) == (150, 15)
    assert abs(d["cost_usd"] - 0.03) < 1e-12
    assert d["latency_max_s"] == 2.0 and abs(d["latency_mean_s"] - 3.5 / 3) < 1e-12
    assert CallStats.from_dict(d).to_dict() == d


def test_merge_and_per_agent():
    by = StatsByAgent()
    a, b, c = _replies()
    by.record("uav", a)
    by.record("uav", b)
    by.record("ugv", c)
    d = by.to_dict()
    assert d["uav"]["calls"] == 2 and d["ugv"]["calls"] == 1 and d["total"]["calls"] == 3
    merged = by.merge(StatsByAgent.from_dict(d))
    assert merged.to_dict()["total"]["calls"] == 6
    assert merged.get("ugv").failures == {"no_json": 2}
    assert by.to_dict() == d  # merge did not change its inputs


def test_recording_client():
    import numpy as np

    rc = RecordingClient(OfflineVLM())
    img = np.zeros((60, 80, 3), np.uint8)
    rc.query("drive_fpv", "TASK: drive_fpv\nThe goal is 3.0 m away, straight ahead.", [img])
    assert rc.stats.calls == 1 and rc.stats.prompt_tokens > 0
