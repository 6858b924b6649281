"""Executors with a trivial episode function: records come back, raising and crashing
episodes become error records, the batch goes on; the bounded VLM client."""

from __future__ import annotations

import hashlib
import os
import threading
import time

import pytest

from agc_agents.bench.executors import run_batch
from agc_agents.bench.records import AgentOutcome
from agc_agents.bench.remote import LimitedClient
from agc_agents.bench.runner import EpisodeSpec, derive_seed, run_episode
from agc_agents.vlm.redact import scrub
from agc_agents.vlm.types import RateLimited, VLMReply


def trivial_episode(spec: EpisodeSpec):
    """Succeeds on even episodes; episode 3 raises; episode 5 kills its process."""
    if spec.episode == 3:
        raise RuntimeError("episode 3 is broken, key sk-abcdefghijklmnopqrstuv")
    if spec.episode == 5 and spec.team_options.get("crash"):
        os._exit(17)
    win = spec.episode % 2 == 0
    return spec.base_record(
        agents={
            "uav": AgentOutcome(
                success=win,
                arrival_time=10.0 if win else None,
                final_distance=2.0 if win else 30.0,
                shortest_path=50.0,
                path_length=50.0,
                path_length_at_arrival=50.0,
            ),
            "ugv": AgentOutcome(active=False),
        },
        success=win,
        config={"pid": os.getpid()},
    )


def specs(n, **team_options):
    return [
        EpisodeSpec(
            method="m",
            team="m",
            suite="s",
            episode=i,
            run=0,
            seed=derive_seed(0, i, 0),
            team_options=team_options,
        )
        for i in range(n)
    ]


@pytest.mark.parametrize("executor", ["serial", "threads", "processes"])
def test_batch_goes_on_after_an_error(executor):
    got = []
    n = run_batch(specs(6), trivial_episode, got.append, executor=executor, workers=2)
    assert n == 6
    by_ep = {r.episode: r for r in got}
    assert sorted(by_ep) == list(range(6))
    assert by_ep[3].status == "error"
    assert "RuntimeError: episode 3 is broken" in by_ep[3].error
    assert "sk-abc" not in by_ep[3].error  # scrubbed
    assert all(by_ep[i].ok for i in (0, 1, 2, 4, 5))
    assert by_ep[4].success and not by_ep[1].success
    if executor == "processes":
        assert {r.config["pid"] for r in got if r.ok} - {os.getpid()}


def test_dead_worker_is_recorded_and_pool_rebuilt():
    got = []
    n = run_batch(
        specs(8, crash=True), trivial_episode, got.append, executor="processes", workers=2
    )
    assert n == 8
    by_ep = {r.episode: r for r in got}
    assert sorted(by_ep) == list(range(8))
    assert by_ep[5].status == "error" and "worker process died" in by_ep[5].error
    assert all(by_ep[i].ok for i in (0, 1, 2, 4, 6, 7))


def test_seed_derivation_is_stable():
    assert derive_seed(0, 3, 1) == derive_seed(0, 3, 1)
    seeds = {derive_seed(b, e, r) for b in (0, 1) for e in range(20) for r in range(2)}
    assert len(seeds) == 80
    # the documented recipe, so seeds stay the same across versions and machines
    digest = hashlib.sha256(b"0|0|0").digest()
    assert derive_seed(0, 0, 0) == int.from_bytes(digest[:4], "big") & 0x7FFFFFFF


def test_scrub(monkeypatch):
    monkeypatch.setenv("MY_API_KEY", "supersecretvalue123")
    text = "failed with supersecretvalue123 and Bearer abcdefghijklmnop1234 api_key=xyz12345678"
    out = scrub(text)
    assert "supersecret" not in out and "abcdefghijklmnop1234" not in out
    assert "xyz12345678" not in out and "<MY_API_KEY>" in out


class SlowClient:
    model = "slow"

    def __init__(self, rate_limit_first: int = 0):
        self.active = 0
        self.peak = 0
        self.calls = 0
        self.lock = threading.Lock()
        self.rate_limit_first = rate_limit_first

    def query(self, task, prompt, images, seed=None):
        with self.lock:
            self.active += 1
            self.calls += 1
            self.peak = max(self.peak, self.active)
            limited = self.calls <= self.rate_limit_first
        time.sleep(0.02)
        with self.lock:
            self.active -= 1
        if limited:
            return VLMReply(task, error=RateLimited("429"), extra={"retry_after": 0.01})
        return VLMReply(task, parsed={"point": [1, 2]})


def test_limited_client_bounds_in_flight():
    inner = SlowClient()
    client = LimitedClient(inner, max_in_flight=2)
    threads = [threading.Thread(target=client.query, args=("locate", "p", [])) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert inner.calls == 8
    assert inner.peak <= 2 and client.peak_in_flight == inner.peak


def test_limited_client_cools_down_after_a_rate_limit_without_retrying():
    waits = []
    inner = SlowClient(rate_limit_first=1)
    client = LimitedClient(inner, max_in_flight=1, sleep=waits.append)
    first = client.query("locate", "p", [])
    assert not first.ok and inner.calls == 1 and client.rate_limited == 1  # no retry here
    second = client.query("locate", "p", [])
    assert second.ok and inner.calls == 2
    assert len(waits) == 1 and 0 < waits[0] <= 0.01  # the server's retry_after, for everyone


def test_limited_client_paces_requests():
    waits = []
    client = LimitedClient(SlowClient(), max_in_flight=4, rpm=600, sleep=waits.append)
    for _ in range(3):
        client.query("locate", "p", [])
    # 600 rpm = one slot per 0.1 s: the 2nd and 3rd calls wait for slots 0.1 and 0.2 s
    # after the first (the fake sleep does not advance the clock)
    assert len(waits) == 2
    assert 0 < waits[0] <= 0.1 and waits[0] < waits[1] <= 0.2


def sleepy_episode(spec: EpisodeSpec):
    """Episode 1 hangs (as in C code that never returns); the others succeed."""
    if spec.episode == 1:
        time.sleep(120)
    return trivial_episode(spec)


def test_an_overdue_worker_is_killed_and_the_batch_goes_on():
    got = []
    t0 = time.monotonic()
    n = run_batch(
        specs(4), sleepy_episode, got.append, executor="processes", workers=2, time_limit_s=15.0
    )
    # 15 s: a worker's start-up on a loaded machine must not count against the others.
    assert n == 4 and time.monotonic() - t0 < 110
    by_ep = {r.episode: r for r in got}
    assert by_ep[1].error_kind == "deadline" and "wall-time limit of 15 s" in by_ep[1].error
    assert by_ep[0].ok and by_ep[2].ok, [by_ep[i].error for i in (0, 2)]
    assert by_ep[3].error_kind == "exception"  # trivial_episode's episode 3 raises


def test_an_episode_past_its_wall_time_limit_is_an_error_record():
    from dataclasses import replace

    spec = replace(
        specs(1)[0], team="uav-3dspf", method="uav-3dspf", suite="town10hd", wall_limit_s=1e-6
    )
    got = []
    run_batch([spec], run_episode, got.append, executor="serial")
    (rec,) = got
    assert rec.status == "error" and rec.error_kind == "deadline"
    assert "exceeded its wall-time limit" in rec.error


def test_should_stop_ends_the_batch_between_episodes():
    got = []
    n = run_batch(
        specs(6), trivial_episode, got.append, executor="serial", should_stop=lambda: len(got) >= 2
    )
    assert n == 2 and [r.episode for r in got] == [0, 1]


def threads_episode(spec: EpisodeSpec):
    """A record whose config holds the worker's cv2 thread count."""
    import cv2

    return spec.base_record(
        agents={"uav": AgentOutcome(active=False), "ugv": AgentOutcome(active=False)},
        config={"cv2_threads": cv2.getNumThreads()},
    )


def test_process_workers_share_the_cores_with_cv2():
    from agc_agents.bench.executors import default_workers, image_threads

    cores = default_workers()
    assert image_threads(cores) == 1 and image_threads(1) == cores
    import cv2
    import numpy as np

    before = cv2.getNumThreads()
    # this process's pool at work first: a forked worker must not try to resize its copy
    cv2.resize(np.zeros((960, 1280, 3), np.uint8), (640, 480))
    for method in ("spawn", "fork"):
        records = []
        run_batch(specs(2), threads_episode, records.append, "processes", 2, start_method=method,
                  time_limit_s=60.0)  # fmt: skip
        assert [r.config.get("cv2_threads") for r in records] == [image_threads(2)] * 2, method
    assert cv2.getNumThreads() == before  # the parent's setting is back


def test_a_worker_keeps_to_the_conditions_it_ran_last():
    import collections

    from agc_agents.bench.executors import conditions, take_next

    def spec(ep, method, **env_options):
        return EpisodeSpec(method=method, team="m", suite="s", episode=ep, run=0,
                           seed=derive_seed(0, ep, 0), env_options=env_options)  # fmt: skip

    a0, b0, a1, b1 = spec(0, "a"), spec(0, "b"), spec(1, "a"), spec(1, "b")
    assert conditions(a0) == conditions(b0) != conditions(a1)
    assert conditions(spec(0, "a", **{"traffic.cars": 0})) != conditions(a0)
    todo = collections.deque([a0, b0, a1, b1])
    assert take_next(todo, None, set()) is a0
    assert take_next(todo, None, {conditions(a0)}) is a1  # another worker is on episode 0
    assert take_next(todo, conditions(a0), {conditions(a1)}) is b0
    assert take_next(todo, conditions(a0), {conditions(a1)}) is b1  # none left: the first
    assert not todo
