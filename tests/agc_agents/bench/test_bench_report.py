"""Reports: summary files from records, and `agc-vln report` rebuilding them."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from agc_agents.bench import published
from agc_agents.bench.metrics import SUMMARY_KEYS
from agc_agents.bench.records import RecordWriter, RunDir
from agc_agents.bench.report import build_report, format_cell, markdown_table
from agc_agents.cli import main


@pytest.fixture
def run_dir(tmp_path, paper_like_records, make_record, make_agent):
    rd = RunDir(tmp_path / "run")
    rd.open({"protocol": {"seed": 0}, "methods": ["agc-vln", "uav-3dspf"], "seed": 0})
    extra = [
        make_record(
            "uav-3dspf",
            episode=i,
            uav=make_agent(
                i == 0,
                60.0 if i == 0 else None,
                3.0 if i == 0 else 40.0,
                80.0,
                80.0 if i == 0 else None,
                60.0,
                calls=13,
            ),
            ugv=make_agent(active=False),
        )
        for i in range(2)
    ]
    err = make_record("uav-3dspf", episode=5, status="error", error="Traceback\nValueError: x")
    with RecordWriter(rd.records_path) as w:
        for r in [*paper_like_records, *extra, err]:
            w.write(r)
    return rd


def test_summary_files(run_dir):
    report = build_report(run_dir.path, figures=False)
    summary = json.loads((run_dir.path / "summary.json").read_text())
    assert list(summary) == ["agc-vln", "uav-3dspf"]
    for row in summary.values():
        assert tuple(row) == SUMMARY_KEYS
    agc = summary["agc-vln"]
    assert agc["episodes"] == 4
    assert agc["SR_joint"] == pytest.approx(0.75) and agc["CG"] == pytest.approx(0.25)
    assert agc["NE"] == pytest.approx(6.5)
    spf = summary["uav-3dspf"]
    assert spf["episodes"] == 2  # the error record is not counted
    assert spf["SR_UGV"] is None and spf["path_ugv"] is None and spf["CG"] == 0.0
    assert spf["SR_UAV"] == pytest.approx(0.5)

    md = (run_dir.path / "summary.md").read_text()
    assert f"AGC-VLN, {published.LABEL}" in md
    assert "| 75.0% | 50.0% | 77.0% | 62.0% | 10.9±16.2 | +27.0% | 82.2±27.0 |" in md
    assert "Failure attribution" in md and "Errors (1 episodes" in md
    with (run_dir.path / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    sources = [(r["method"], r["source"]) for r in rows]
    assert ("agc-vln", "ours") in sources and ("agc-vln", published.LABEL) in sources
    ours = next(r for r in rows if r["method"] == "agc-vln" and r["source"] == "ours")
    assert float(ours["SR_joint"]) == pytest.approx(0.75)
    details = json.loads((run_dir.path / "details.json").read_text())
    assert details["attribution"]["agc-vln"]["failed"] == 1
    assert len(details["errors"]) == 1
    assert report.summaries["agc-vln"].time.n == 3


def test_cli_report_reproduces_summary(run_dir, capsys):
    build_report(run_dir.path, figures=False)
    first = (run_dir.path / "summary.json").read_text()
    (run_dir.path / "summary.json").unlink()
    (run_dir.path / "summary.md").unlink()
    assert main(["report", str(run_dir.path), "--no-figures"]) == 0
    assert (run_dir.path / "summary.json").read_text() == first
    out = capsys.readouterr().out
    assert "| agc-vln | 4 (4) | 50.0% | 50.0% | 75.0% |" in out


def test_console_script_report(run_dir):
    proc = subprocess.run(
        [sys.executable, "-m", "agc_agents.cli", "report", str(run_dir.path), "--no-figures"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "published (paper)" in proc.stdout


def test_report_missing_dir(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope")]) == 1


def test_cells():
    assert format_cell("CG", 0.27) == "+27.0%"
    assert format_cell("CG", 0.0) == "0.0%"
    assert format_cell("SR_UGV", None) == "—"
    assert format_cell("NE", (10.9, 16.2)) == "10.9±16.2"


def test_variants_have_no_published_row(make_record):
    from agc_agents.bench.metrics import summarize

    r = make_record("agc-vln@altitude=30", variant={"axis": "altitude", "value": 30})
    table = markdown_table(summarize([r]))
    assert published.LABEL not in table


def test_figures(run_dir, make_record, make_agent):
    pytest.importorskip("matplotlib")
    from agc_agents.bench.records import RecordWriter

    with RecordWriter(run_dir.records_path) as w:
        for alt, succ in ((30, False), (60, True), (90, True)):
            w.write(
                make_record(
                    f"agc-vln@altitude={alt}",
                    variant={"axis": "altitude", "value": alt},
                    uav=make_agent(succ, 50.0 if succ else None, 3.0, 60.0, 60.0, 60.0),
                )
            )
    report = build_report(run_dir.path, figures=True, trajectories=[])
    fig = run_dir.path / "figures" / "ablation_altitude_agc-vln.png"
    assert fig in report.files and fig.stat().st_size > 5000
    assert "### agc-vln: altitude" in (run_dir.path / "summary.md").read_text()


def test_rows_say_what_they_rest_on(make_record, make_agent):
    from agc_agents.bench.report import row_bases

    def rec(team, **team_options):
        r = make_record(team, uav=make_agent(), ugv=make_agent())
        r.config = {"team_options": team_options, "env": {"uav_altitude": 60.0}}
        return r

    bases = row_bases(
        [
            rec("agc-vln"),
            rec("agc-vln-perceived"),
            rec("uav-spf"),
            rec("ugv-fpv"),
            rec("uav-3dspf"),
        ]
    )
    assert bases["agc-vln"].startswith("oracle GOAL") and "as released" in bases["agc-vln"]
    assert bases["agc-vln-perceived"].startswith("perceived GOAL")
    assert "no pixels in prompt" in bases["agc-vln-perceived"]
    assert "3D success rule at a fixed 60 m" in bases["uav-spf"]
    assert "distance and bearing" in bases["ugv-fpv"]
    assert bases["uav-3dspf"] == ""
    assert row_bases([rec("ugv-fpv", goal_in_prompt=False)])["ugv-fpv"].startswith("no goal")


def test_missing_matplotlib_is_said(tmp_path, paper_like_records, monkeypatch):
    from agc_agents.bench import plots

    monkeypatch.setattr(plots, "available", lambda: False)
    report = build_report(tmp_path, records=paper_like_records)
    assert any("matplotlib is not installed" in n for n in report.notes)
    assert "pip install 'agc-vln[plots]'" in (tmp_path / "summary.md").read_text()


def test_collisions_by_kind_and_each_method_along_an_axis(run_dir, make_record, make_agent):
    from agc_agents.bench.records import RecordWriter

    with RecordWriter(run_dir.records_path) as w:
        for team, hits in (("agc-vln", 2), ("ugv-fpv", 0)):
            for value, ok in ((0, True), ("heavy", False)):
                ugv = make_agent(ok, 40.0 if ok else None, 3.0, 60.0, 60.0, 60.0,
                                 collisions_by_kind={"traffic": hits, "pedestrian": 1,
                                                     "building": 0})  # fmt: skip
                w.write(make_record(f"{team}@traffic={value}", team=team, ugv=ugv,
                                    variant={"axis": "traffic", "value": value}))  # fmt: skip
    report = build_report(run_dir.path, figures=plots_available(), trajectories=[])
    s = report.summaries["agc-vln@traffic=heavy"]
    assert s.collisions_by_kind["ugv"] == {"traffic": 2.0, "pedestrian": 1.0, "building": 0.0}
    md = (run_dir.path / "summary.md").read_text()
    assert "| traffic | pedestrian | building |" in md
    assert "| agc-vln@traffic=heavy | UGV | 2.00 | 1.00 | 0.00 |" in md
    assert "| ugv-fpv@traffic=0 | UGV | 0.00 | 1.00 | 0.00 |" in md
    assert "### traffic: SR_joint of each method" in md and "| heavy | 0.0% | 0.0% |" in md
    if plots_available():
        assert run_dir.path / "figures" / "ablation_traffic.png" in report.files


def plots_available() -> bool:
    from agc_agents.bench import plots

    return plots.available()


def test_published_rows_only_beside_the_published_suite(tmp_path, paper_like_records):
    import dataclasses

    rd = RunDir(tmp_path / "hard")
    rd.open({"seed": 0, "methods": ["agc-vln"]})
    with RecordWriter(rd.records_path) as w:
        for r in paper_like_records:
            w.write(dataclasses.replace(r, suite="town10hd-hard"))
    build_report(rd.path, figures=False)
    assert published.LABEL not in (rd.path / "summary.md").read_text()
    with (rd.path / "summary.csv").open() as f:
        assert {r["source"] for r in csv.DictReader(f)} == {"ours"}


def test_success_by_road_distance_bin(make_record, make_agent):
    from agc_agents.bench.report import distance_bins_markdown

    records = [
        make_record(episode=i, ugv=make_agent(ok, 40.0 if ok else None, 3.0, 90.0, 80.0, ref))
        for i, (ok, ref) in enumerate([(True, 50.0), (False, 60.0), (True, 120.0), (True, 400.0)])
    ]
    table = distance_bins_markdown(records)
    assert "| 0-80 m | 80-150 m | 150-300 m | 300+ m |" in table
    assert "| agc-vln | 50% (1/2) | 100% (1/1) | — | 100% (1/1) |" in table


def test_a_report_of_several_run_folders_has_a_section_per_suite(tmp_path, paper_like_records):
    import dataclasses

    def run(name, suite, method, variant=None):
        rd = RunDir(tmp_path / name)
        rd.open({"seed": 0, "methods": [method]})
        with RecordWriter(rd.records_path) as w:
            for r in paper_like_records:
                w.write(dataclasses.replace(r, suite=suite, method=method, variant=variant or {}))
        return str(rd.path)

    search = {"axis": "search", "value": "spiral"}
    dirs = [
        run("t10", "town10hd", "agc-vln"),
        run("t10-search", "town10hd", "agc-vln@search=spiral", search),
        run("hard", "town10hd-hard", "agc-vln"),
    ]
    doc = tmp_path / "docs" / "results.md"
    assert main(["report", *dirs, "--no-figures", "--docs", str(doc)]) == 0
    text = doc.read_text()
    t10, hard = text.split("## Suite `town10hd`")[1].split("## Suite `town10hd-hard`")
    assert "| agc-vln | 4 (4) |" in t10 and "| agc-vln@search=spiral | 4 (4) |" in t10
    assert t10.count(published.LABEL) == 1  # AGC-VLN's row, not beside the variant
    assert published.LABEL not in hard and "| agc-vln | 4 (4) |" in hard
    assert "80-150 m" in hard and "Jointly failed" in hard
