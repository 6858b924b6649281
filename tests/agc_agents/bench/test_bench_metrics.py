"""Metrics on hand-made records whose answers were worked out by hand."""

from __future__ import annotations

import math

import pytest

from agc_agents.bench.metrics import (
    SUMMARY_KEYS,
    Stat,
    agent_spl,
    episode_ne,
    episode_spl,
    first_arrival,
    summarize,
)


def test_success_rates_and_cg(paper_like_records):
    s = summarize(paper_like_records)["agc-vln"]
    assert s.episodes == 4
    assert pytest.approx(0.5) == s.SR_UGV  # episodes 0 and 3
    assert pytest.approx(0.5) == s.SR_UAV  # episodes 0 and 1
    assert s.SR_joint == pytest.approx(0.75)  # union: 0, 1, 3
    assert pytest.approx(0.25) == s.CG  # 0.75 - min(0.5, 0.5)


def test_spl_uses_first_arrival_and_path_until_arrival(paper_like_records):
    r0, r1, r2, r3 = paper_like_records
    # episode 0: the UGV arrives first (50 s < 70 s): 50 / max(60, 50)
    assert first_arrival(r0) == ("ugv", 50.0)
    assert episode_spl(r0) == pytest.approx(50 / 60)
    assert episode_spl(r1) == pytest.approx(60 / 100)
    assert episode_spl(r2) == 0.0
    # shorter than the shortest path (cut a corner): capped at 1
    assert episode_spl(r3) == pytest.approx(1.0)
    s = summarize(paper_like_records)["agc-vln"]
    assert pytest.approx((50 / 60 + 0.6 + 0 + 1) / 4) == s.SPL
    assert pytest.approx((64 / 80 + 0.6) / 4) == s.SPL_UAV
    assert pytest.approx((50 / 60 + 1.0) / 4) == s.SPL_UGV


def test_ne_time_calls_paths(paper_like_records):
    s = summarize(paper_like_records)["agc-vln"]
    assert [episode_ne(r) for r in paper_like_records] == [3.0, 2.0, 20.0, 1.0]
    assert s.NE.mean == pytest.approx(6.5)
    assert s.NE.std == pytest.approx(math.sqrt(245 / 3))
    # first arrivals of the jointly successful episodes: 50, 100, 80
    assert s.time.n == 3
    assert s.time.mean == pytest.approx(230 / 3)
    assert s.time.std == pytest.approx(
        math.sqrt(((50 - 230 / 3) ** 2 + (100 - 230 / 3) ** 2 + (80 - 230 / 3) ** 2) / 2)
    )
    assert s.vlm_calls.mean == pytest.approx((9 + 12 + 10 + 6) / 4)
    assert s.path_uav.mean == pytest.approx((90 + 100 + 120 + 10) / 4)
    assert s.path_ugv.mean == pytest.approx((70 + 40 + 35 + 45) / 4)


def test_single_agent_method_ignores_idle_teammate(make_record, make_agent):
    # the idle UGV sits 1 m from the goal: it must not count for NE, SR or SPL
    recs = [
        make_record(
            "uav-3dspf",
            episode=i,
            uav=make_agent(
                i == 0,
                40.0 if i == 0 else None,
                4.0 if i == 0 else 30.0,
                70.0,
                70.0 if i == 0 else None,
                56.0,
                calls=13,
            ),
            ugv=make_agent(False, None, 1.0, 0.0, None, 50.0, calls=0, active=False),
        )
        for i in range(2)
    ]
    s = summarize(recs)["uav-3dspf"]
    assert s.SR_UGV is None and s.path_ugv is None
    assert pytest.approx(0.5) == s.SR_UAV
    assert s.SR_joint == pytest.approx(0.5)
    assert s.CG == 0.0
    assert s.NE.mean == pytest.approx(17.0)
    assert pytest.approx(0.5 * 56 / 70) == s.SPL
    row = s.summary_row()
    assert tuple(row) == SUMMARY_KEYS
    assert row["SR_UGV"] is None and row["path_ugv"] is None and row["CG"] == 0.0


def test_arrival_tie_goes_to_higher_spl(make_record, make_agent):
    r = make_record(
        uav=make_agent(True, 30.0, 2.0, 90.0, 90.0, 60.0),
        ugv=make_agent(True, 30.0, 3.0, 55.0, 55.0, 50.0),
    )
    assert first_arrival(r)[0] == "ugv"
    assert episode_spl(r) == pytest.approx(50 / 55)
    assert agent_spl(r, "uav") == pytest.approx(60 / 90)


def test_errors_count_for_nothing(paper_like_records, make_record):
    err = make_record(episode=9, status="error", error="Traceback ...")
    s = summarize([*paper_like_records, err])["agc-vln"]
    assert s.episodes == 4 and s.errors == 1
    assert s.SR_joint == pytest.approx(0.75)


def test_stat_edge_cases():
    assert Stat.of([]) == Stat(None, None, 0)
    assert Stat.of([3.0]) == Stat(3.0, None, 1)
    assert Stat.of([1.0, float("inf"), 3.0]) == Stat(2.0, math.sqrt(2.0), 2)


def test_identical_runs_are_one_draw(paper_like_records):
    from dataclasses import replace

    from agc_agents.bench.metrics import identical_runs, outcome_fingerprint

    again = [replace(r, run=1, seed=r.seed + 7) for r in paper_like_records[:2]]
    other = replace(paper_like_records[2], run=1, seed=99)
    other.agents = {**other.agents, "ugv": replace(other.agents["ugv"], final_distance=8.0)}
    records = [*paper_like_records, *again, other]
    assert outcome_fingerprint(again[0]) == outcome_fingerprint(paper_like_records[0])
    assert outcome_fingerprint(other) != outcome_fingerprint(paper_like_records[2])
    assert identical_runs(records) == [
        {"suite": "town10hd", "episode": 0, "run": 1, "same_as_run": 0},
        {"suite": "town10hd", "episode": 1, "run": 1, "same_as_run": 0},
    ]
    s = summarize(records)["agc-vln"]
    assert (s.episodes, s.distinct_episodes, s.distinct_draws) == (7, 4, 5)
    assert len(s.identical_runs) == 2
    # NE: the mean over all 7 runs, the std (and n) over the 5 distinct draws
    ne_all = [3.0, 2.0, 20.0, 1.0, 3.0, 2.0, 8.0]
    ne_distinct = [3.0, 2.0, 20.0, 1.0, 8.0]
    assert s.NE.mean == pytest.approx(sum(ne_all) / 7)
    assert s.NE.n == 5 and s.NE.std == pytest.approx(Stat.of(ne_distinct).std)
    # rates still count every run
    assert s.SR_joint == pytest.approx(5 / 7)


def test_a_level_that_repeats_another_levels_runs_is_flagged(paper_like_records):
    from dataclasses import replace

    from agc_agents.bench.metrics import identical_levels
    from agc_agents.bench.report import identical_levels_markdown

    def level(value, records):
        variant = {"axis": "appearance", "value": value}
        return [replace(r, method=f"agc-vln@appearance={value}", variant=variant) for r in records]

    fixed = level("fixed", paper_like_records)
    blur = level("motion_blur", paper_like_records)  # the same outcomes, other labels
    fog = level("fog", paper_like_records)
    fog[1].agents = {**fog[1].agents, "ugv": replace(fog[1].agents["ugv"], final_distance=8.0)}
    partial = level("rain", paper_like_records[:3])  # fewer runs: not the same level
    flagged = identical_levels([*fixed, *blur, *fog, *partial])
    assert flagged == [
        {
            "team": "agc-vln",
            "axis": "appearance",
            "level": "motion_blur",
            "same_as": "fixed",
            "runs": 4,
        }  # fmt: skip
    ]
    lines = identical_levels_markdown([*fixed, *blur, *fog])
    assert any("`motion_blur` = `fixed` (all 4 runs)" in line for line in lines)
    assert identical_levels(fixed) == [] and identical_levels_markdown(fixed) == []
    assert identical_levels(paper_like_records) == []  # not an ablation
