import numpy as np
import pytest

from agc_agents.latency import DelayedVLM, LatencyConfig, call_seed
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
            "seed": call_seed(None, "agent", 0),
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


class SeedLog:
    """A client that records the seed of every request."""

    model = "seed-log"

    def __init__(self):
        self.seeds = []

    def query(self, task, prompt, images, seed=None):
        self.seeds.append(seed)
        return OfflineVLM(temperature=0.0).query(task, prompt, images)


def _draws(seed, agent="uav", n=6, mode="sampled"):
    log = SeedLog()
    vlm = DelayedVLM(log, LatencyConfig(mode, 3.0, 0.4), agent=agent)
    vlm.reset(seed)
    delays = []
    for k in range(n):
        vlm.submit(10.0 * k, "locate", PROMPT, [IMAGE])
        delays.append(vlm.calls[-1]["delivered"] - 10.0 * k)
        assert vlm.poll(1e9) is not None
    return log.seeds, delays


def test_request_seeds_come_from_the_episode_seed_and_call_index():
    seeds, _ = _draws(7)
    assert seeds == [call_seed(7, "uav", k) for k in range(6)]
    assert len(set(seeds)) == 6  # one per call
    assert _draws(7)[0] == seeds  # the same episode draws them again
    assert set(_draws(8)[0]).isdisjoint(seeds)  # another episode, other draws
    assert set(_draws(7, agent="ugv")[0]).isdisjoint(seeds)  # agents draw independently


def test_sampled_latency_is_lognormal_and_reproducible():
    _, a = _draws(3)
    assert _draws(3)[1] == a and _draws(4)[1] != a
    assert all(d > 0 for d in a) and len(set(a)) == len(a)
    log = SeedLog()
    vlm = DelayedVLM(log, LatencyConfig("sampled", 2.0, 0.5), agent="uav")
    vlm.reset(0)
    rng = vlm._latency_rng
    d = np.array([vlm.latency.delay(None, rng) for _ in range(4000)])
    assert np.median(d) == pytest.approx(2.0, rel=0.05)
    assert np.std(np.log(d)) == pytest.approx(0.5, rel=0.05)
    with pytest.raises(ValueError):
        LatencyConfig("sampled").delay(None)


def test_team_reset_hands_the_seed_to_every_agent():
    from agc_agents import make_team

    team = make_team("agc-vln", vlm=OfflineVLM())
    team.reset({"uav": {}, "ugv": {}}, seed=11)
    assert team.policies["uav"].vlm._seed == 11 and team.policies["ugv"].vlm._seed == 11


@pytest.mark.parametrize(
    "kwargs", [{"mode": "slow"}, {"seconds": -1.0}, {"mode": "sampled", "sigma": -0.1}]
)
def test_bad_config(kwargs):
    with pytest.raises(ConfigError):
        LatencyConfig(**kwargs)
