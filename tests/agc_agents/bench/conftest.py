"""Hand-made episode records for the benchmark's tests."""

from __future__ import annotations

import pytest

from agc_agents.bench.records import AgentOutcome, EpisodeRecord


def agent(
    success: bool = False,
    arrival: float | None = None,
    final: float = 50.0,
    path: float = 0.0,
    at_arrival: float | None = None,
    shortest: float | None = 50.0,
    calls: int = 0,
    active: bool = True,
    min_distance: float | None = None,
    collisions_by_kind: dict | None = None,
) -> AgentOutcome:
    return AgentOutcome(
        active=active,
        success=success,
        arrival_time=arrival,
        final_distance=final,
        min_distance=min_distance if min_distance is not None else final,
        path_length=path,
        path_length_at_arrival=at_arrival,
        shortest_path=shortest,
        collisions=sum((collisions_by_kind or {}).values()),
        collisions_by_kind=dict(collisions_by_kind or {}),
        vlm={"calls": calls, "ok": calls, "failed": 0, "failures": {}},
    )


def record(
    method: str = "agc-vln",
    episode: int = 0,
    run: int = 0,
    uav: AgentOutcome | None = None,
    ugv: AgentOutcome | None = None,
    team: str | None = None,
    **fields,
) -> EpisodeRecord:
    r = EpisodeRecord(
        method=method,
        suite="town10hd",
        episode=episode,
        run=run,
        seed=1000 + episode,
        team=team or method.split("@")[0],
        agents={"uav": uav or agent(), "ugv": ugv or agent()},
        **fields,
    )
    return r


@pytest.fixture
def make_agent():
    return agent


@pytest.fixture
def make_record():
    return record


@pytest.fixture
def paper_like_records():
    """Four agc-vln episodes with hand-computed metrics (see test_bench_metrics.py)."""
    return [
        record(
            episode=0,
            uav=agent(True, 70.0, 3.0, 90.0, 80.0, 64.0, calls=5),
            ugv=agent(True, 50.0, 4.0, 70.0, 60.0, 50.0, calls=4),
        ),
        record(
            episode=1,
            uav=agent(True, 100.0, 2.0, 100.0, 100.0, 60.0, calls=6),
            ugv=agent(False, None, 30.0, 40.0, None, 55.0, calls=6),
        ),
        record(
            episode=2,
            uav=agent(False, None, 40.0, 120.0, None, 61.0, calls=10),
            ugv=agent(False, None, 20.0, 35.0, None, 52.0, calls=0),
        ),
        record(
            episode=3,
            uav=agent(False, None, 50.0, 10.0, None, 62.0, calls=3),
            ugv=agent(True, 80.0, 1.0, 45.0, 40.0, 50.0, calls=3),
        ),
    ]
