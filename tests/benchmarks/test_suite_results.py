"""benchmarks/suite_results.py: one run per output folder, the commit read once, and the
doc rebuilt from the stored runs."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import suite_results  # noqa: E402

from agc_agents.bench.records import AgentOutcome, EpisodeRecord, RecordWriter  # noqa: E402

HOLD = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    sys.path.insert(0, sys.argv[1])
    import suite_results
    with suite_results.RunLock(Path(sys.argv[2])):
        print("held", flush=True)
        time.sleep(120)
    """
)


def test_a_second_run_on_the_same_output_is_refused(tmp_path, capsys):
    out = tmp_path / "runs"
    first = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(BENCHMARKS), str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert first.stdout.readline().strip() == "held"
        argv = ["--out", str(out), "--suites", "town10hd", "--docs", str(tmp_path / "r.md")]
        assert suite_results.main(argv) == 2
        err = capsys.readouterr().err
        assert f"in use by another suite_results run (pid {first.pid}" in err
        assert [p.name for p in out.iterdir()] == [suite_results.RunLock.NAME]  # nothing run
    finally:
        first.kill()
        first.wait()
    # the killed run's lock is stale: the next run takes it over, and lets it go
    lock = suite_results.RunLock(out)
    with lock:
        assert json.loads(lock.path.read_text())["pid"] != first.pid
    assert not lock.path.exists()


def test_a_run_stops_when_the_checkout_changed_under_it():
    with pytest.raises(SystemExit, match="the checkout changed during the run .started on 0abc"):
        suite_results.check_code("0abc")
    suite_results.check_code(suite_results.commit())  # unchanged: goes on


def _store(base: Path, suite: str, started: str, wins: int) -> None:
    (base).mkdir(parents=True)
    (base / "run.json").write_text(json.dumps({"commit": base.name, "started": started}))
    (base / suite).mkdir()
    timing = {"wall_s": 120.0, "load": [1.0, 2.0], "cores": 2, "episodes": "0-3", "runs": 1}
    (base / suite / "wall.json").write_text(json.dumps(timing))
    with RecordWriter(base / suite / "methods" / "episodes.jsonl") as w:
        for episode in range(4):
            win = episode < wins
            uav = AgentOutcome(
                success=win,
                arrival_time=30.0 if win else None,
                final_distance=2.0 if win else 40.0,
                path_length=60.0,
                path_length_at_arrival=60.0 if win else None,
                shortest_path=55.0,
            )
            rec = EpisodeRecord(
                method="uav-3dspf",
                suite=suite,
                episode=episode,
                run=0,
                seed=episode,
                team="uav-3dspf",
                agents={"uav": uav, "ugv": AgentOutcome(active=False)},
                success=win,
            )
            w.write(rec)


def test_report_only_rebuilds_the_doc_from_each_suites_newest_run(tmp_path):
    out, doc = tmp_path / "runs", tmp_path / "results.md"
    _store(out / "1111111", "town01-easy", "2026-12-01T10:00:00Z", wins=1)
    _store(out / "2222222", "town01-easy", "2026-12-02T10:00:00Z", wins=3)  # newer
    argv = ["--report-only", "--out", str(out), "--docs", str(doc), "--suites", "town01-easy"]
    assert suite_results.main(argv) == 0
    text = doc.read_text()
    assert "## Suite `town01-easy`" in text and "Code: commit `2222222`" in text
    assert "**A quick pass** (episodes 0-3, 1 run)" in text and "2.0 min on 2 cores" in text
    assert "| uav-3dspf | 4 (4) | — | 75.0% |" in text  # SR_UAV of the newer run
    assert suite_results.main([*argv, "--commit", "1111111"]) == 0
    text = doc.read_text()
    assert "Code: commit `1111111`" in text and "| uav-3dspf | 4 (4) | — | 25.0% |" in text


def test_the_maintainers_notes_survive_a_regeneration(tmp_path):
    out, doc = tmp_path / "runs", tmp_path / "results.md"
    _store(out / "2222222", "town01-easy", "2026-12-02T10:00:00Z", wins=3)
    argv = ["--report-only", "--out", str(out), "--docs", str(doc), "--suites", "town01-easy"]
    assert suite_results.main(argv) == 0
    start, end = suite_results.NOTES
    note = f"{start}\nHow these runs were made: by hand.\n{end}"
    text = doc.read_text()
    at = text.index("## Suite")
    doc.write_text(text[:at] + note + "\n\n" + text[at:])
    for _ in range(2):
        assert suite_results.main(argv) == 0
        text = doc.read_text()
        assert text.count(note) == 1 and text.index(note) < text.index("## Suite `town01-easy`")
