import numpy as np
import pytest

from agc_agents.latency import DelayedVLM, LatencyConfig
from agc_agents.vlm import prompts
from agc_agents.vlm.offline import OfflineVLM
from agc_env.config import ConfigError

IMAGE = np.full((240, 320, 3), 90, np.uint8)
PROMPT = prompts.locate(None, (320, 240))


def test_fixed_latency_delivers_after_the_delay():
    vlm = DelayedVLM(OfflineVLM(), LatencyConfig("fixed", 3.0))
    assert not vlm.busy and vlm.poll(0.0) is None
    vlm.submit(1.0, "locate", PROMPT, [IMAGE], context="pose-at-capture")
    assert vlm.busy
    with pytest.raises(RuntimeError):
        vlm.submit(1.5, "locate", PROMPT, [IMAGE])
    assert vlm.poll(3.95) is None
    reply, context = vlm.poll(4.0)
    assert reply.task == "locate" and context == "pose-at-capture"
    assert not vlm.busy and vlm.poll(10.0) is None
    assert vlm.calls == [
        {
            "task": "locate",
            "issued": 1.0,
            "delivered": 4.0,
            "ok": reply.ok,
            "error": None if reply.error is None else reply.error.kind,
        }
    ]
    assert vlm.stats.calls == 1


def test_no_latency_delivers_on_the_same_step():
    vlm = DelayedVLM(OfflineVLM(), LatencyConfig("none"))
    vlm.submit(2.0, "locate", PROMPT, [IMAGE])
    assert vlm.poll(2.0) is not None


def test_measured_latency_uses_the_call_time():
    vlm = DelayedVLM(OfflineVLM(), LatencyConfig("measured"))
    vlm.submit(5.0, "locate", PROMPT, [IMAGE])
    call = vlm.calls[0]
    assert call["delivered"] >= call["issued"] == 5.0
    assert vlm.stats.latency_s == pytest.approx(call["delivered"] - 5.0)


def test_reset_forgets_everything():
    vlm = DelayedVLM(OfflineVLM())
    vlm.submit(0.0, "locate", PROMPT, [IMAGE])
    vlm.reset()
    assert not vlm.busy and vlm.calls == [] and vlm.stats.calls == 0


@pytest.mark.parametrize("kwargs", [{"mode": "slow"}, {"seconds": -1.0}])
def test_bad_config(kwargs):
    with pytest.raises(ConfigError):
        LatencyConfig(**kwargs)
