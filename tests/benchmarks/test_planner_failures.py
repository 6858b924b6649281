"""benchmarks/planner_failures.py: planner names, and its table from existing runs."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import planner_failures  # noqa: E402

from agc_agents.bench.records import AgentOutcome, EpisodeRecord  # noqa: E402


def test_planner_names():
    assert planner_failures.planner_options("exact") == ["vlm.planner=exact"]
    assert planner_failures.planner_options("patch:32") == [
        "vlm.planner=patch",
        "vlm.patch_px=32",
    ]
    for bad in ("patch", "patch:x", "exact:3", "astar"):
        with pytest.raises(ValueError, match="exact' or 'patch:N'"):
            planner_failures.planner_options(bad)


def _record(episode: int, success: bool, check: dict) -> EpisodeRecord:
    def agent(ok: bool) -> AgentOutcome:
        return AgentOutcome(active=True, success=ok, final_distance=3.0 if ok else 40.0)

    return EpisodeRecord(
        method="agc-vln",
        suite="town10hd",
        episode=episode,
        run=0,
        seed=episode,
        team="agc-vln",
        agents={"uav": agent(False), "ugv": agent(success)},
        success=success,
        localisations=[{"world_xy": [0.0, 0.0], "target_distance": 1.0}],
        planned_paths=[{"accepted": True, "world_points": [[0, 0], [1, 1]], "check": check}],
    )


def test_report_from_existing_runs(tmp_path, capsys):
    good = {"buildings": 0, "trees": 0, "off_map": False, "offroad_fraction": 0.0, "valid": True}
    house = {**good, "buildings": 2, "valid": False}
    run = tmp_path / "patch-32"
    run.mkdir()
    records = [_record(0, True, good), _record(1, True, house), _record(2, False, house)]
    (run / "episodes.jsonl").write_text("".join(r.to_json() + "\n" for r in records))
    timing = {"command": "agc-vln bench ...", "commit": "abc1234", "wall_s": 120.0}
    timing |= {"cpu_s": 90.0, "load_start": 1.0, "load_end": 2.0, "finished": "now"}
    (run / "run.json").write_text(json.dumps(timing))
    args = ["--planners", "patch:32", "--out", str(tmp_path), "--report-only", "--no-write"]
    assert planner_failures.main(args) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if "`patch:32`" in line)
    cells = [c.strip() for c in row.strip("|").split("|")]
    # 3 episodes, 2 successes, 1 failure: a path through a house under an oracle GOAL
    assert cells[1:5] == ["3", "2", "1", "1 (100 %)"]
    assert "through_building: 1" in cells[7]
    assert cells[8] == "2 / 2 of 3"  # the survived house crossing counts as undrivable too
