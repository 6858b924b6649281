"""`agc-vln bench` end to end on 3 episodes, and the CLI's argument handling."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from agc_agents.bench.metrics import SUMMARY_KEYS
from agc_agents.bench.runner import derive_seed
from agc_agents.cli import main, parse_episodes, route_settings


def bench(out, *extra):
    cmd = [
        sys.executable,
        "-m",
        "agc_agents.cli",
        "bench",
        "--episodes",
        "0-2",
        "--runs",
        "1",
        "--methods",
        "agc-vln",
        "--set",
        "env.time_budget=20",
        "--no-progress",
        "--out",
        str(out),
        *extra,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def lines(out):
    return sorted((out / "episodes.jsonl").read_text().splitlines())


def test_bench_three_episodes(tmp_path):
    out = tmp_path / "run"
    proc = bench(out, "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    assert "| agc-vln | 3 |" in proc.stdout and "AGC-VLN, published (paper)" in proc.stdout
    records = [json.loads(x) for x in lines(out)]
    assert sorted(r["episode"] for r in records) == [0, 1, 2]
    for r in records:
        assert r["status"] == "ok", r.get("error")
        assert r["seed"] == derive_seed(0, r["episode"], 0)
        assert r["config"]["env"]["time_budget"] == 20.0
    summary = json.loads((out / "summary.json").read_text())
    assert tuple(summary["agc-vln"]) == SUMMARY_KEYS and summary["agc-vln"]["episodes"] == 3
    for name in ("summary.md", "summary.csv", "details.json", "config.json"):
        assert (out / name).is_file()

    # the same command, serially, into another directory: the same records
    other = tmp_path / "serial"
    proc = bench(other, "--executor", "serial", "--no-figures")
    assert proc.returncode == 0, proc.stderr
    assert lines(other) == lines(out)

    # rerun into the first directory: nothing to do, nothing duplicated
    before = lines(out)
    proc = bench(out, "--workers", "2", "--no-figures")
    assert proc.returncode == 0 and lines(out) == before

    # another protocol into the same directory is refused
    proc = bench(out, "--seed", "1", "--no-figures")
    assert proc.returncode == 2 and "another protocol" in proc.stderr

    # the report publishes the summary (and its figures) as a docs page
    doc = tmp_path / "docs" / "results.md"
    assert main(["report", str(out), "--docs", str(doc)]) == 0
    text = doc.read_text()
    assert text.startswith("# Results") and "| agc-vln | 3 |" in text
    assert "not copied from the paper" in text
    for link in re.findall(r"\]\((images/results/[^)]+)\)", text):
        assert (doc.parent / link).is_file()


def test_parse_episodes():
    assert parse_episodes("0-3") == (0, 1, 2, 3)
    assert parse_episodes("3,7,12") == (3, 7, 12)
    assert parse_episodes("5,0-1,5") == (0, 1, 5)
    assert parse_episodes(None) is None and parse_episodes("all") is None
    for bad in ("4-2", "abc", "1-", "-3", "1.5", ",", "0-99999999"):
        with pytest.raises(ValueError, match="--episodes"):
            parse_episodes(bad)


def test_route_settings():
    r = route_settings(
        [
            "env.uav_camera.rate_hz=2",
            "team.annotation=goal",
            "vlm.temperature=0",
            "time_budget=60",
            "team.uav.k_p=1.5",
        ]
    )
    assert r["env"] == {"uav_camera.rate_hz": 2, "time_budget": 60}
    assert r["team"] == {"annotation": "goal", "uav.k_p": 1.5}
    assert r["vlm"] == {"temperature": 0}


@pytest.mark.parametrize(
    "args,msg",
    [
        (["--set", "nonsense=1"], "unknown key"),
        (["--set", "env.dt=5"], "dt"),
        (["--set", "env.no_such_field=1"], "no_such_field"),
        (["--set", "env.time_budget=NaN"], "finite"),
        (["--set", "env.success_radius=inf"], "finite"),
        (["--set", "env.uav_camera.rate_hz=-Infinity"], "finite"),
        (["--set", "team.anotation=goal"], "anotation"),
        (["--set", "team.annotation=sideways"], "annotation"),
        (["--methods", "uav-3dspf", "--set", "team.ugv.tracker=rule"], "uav-3dspf"),
        (["--set", "vlm.temprature=0"], "vlm.temprature"),
        (["--vlm", "openai/x", "--set", "vlm.temprature=0"], "LiteLLMClient"),
        (["--methods", "agc-vlnx"], "unknown method"),
        (["--methods", "no_such_module_x:make"], "cannot import"),
        (["--episodes", "x"], "not an index or a range"),
        (["--episodes", "abc"], "not an index or a range"),
        (["--episodes", "0-999"], "out of range"),
        (["--episodes", "50"], "has 50 episodes (0-49)"),
        (["--episodes", "4-2"], "end before start"),
        (["--suite", "nope"], "unknown suite"),
        (["--suite", "procedural:x"], "procedural"),
        (["--max-in-flight", "0"], "--max-in-flight"),
        (["--rpm", "0"], "--rpm"),
        (["--rpm", "nan"], "--rpm"),
        (["--runs", "0"], "--runs"),
        (["--workers", "0"], "--workers"),
        (["--episode-timeout", "-1"], "--episode-timeout"),
        (["--max-failures", "0"], "--max-failures"),
        (["--ray-address", "auto"], "--executor ray"),
        (["--cache", "a.sqlite", "--replay", "b.sqlite"], "exclusive"),
    ],
)
def test_bad_arguments_exit_2_before_anything_is_written(tmp_path, capsys, args, msg):
    out = tmp_path / "r"
    assert main(["bench", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1, err  # one clear line
    assert "Traceback" not in err
    assert not out.exists()  # no results folder left behind


def test_video_without_imageio_exits_2(tmp_path, capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n == "imageio" else real(n, *a)
    )
    out = tmp_path / "r"
    assert main(["bench", "--video", "1", "--out", str(out)]) == 2
    assert "pip install 'agc-vln[video]'" in capsys.readouterr().err and not out.exists()


def test_replay_of_a_missing_or_corrupt_cache_exits_2(tmp_path, capsys):
    out = tmp_path / "r"
    common = ["bench", "--episodes", "0", "--runs", "1", "--methods", "uav-3dspf"]
    assert main([*common, "--replay", str(tmp_path / "none.sqlite"), "--out", str(out)]) == 2
    assert "no such cache file" in capsys.readouterr().err
    bad = tmp_path / "bad.sqlite"
    bad.write_bytes(b"this is not a database" * 100)
    assert main([*common, "--cache", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "unusable" in err
    assert not out.exists()


def test_ablate_altitude(tmp_path):
    out = tmp_path / "abl"
    rc = main(
        [
            "ablate",
            "altitude",
            "--values",
            "30,90",
            "--episodes",
            "0",
            "--runs",
            "1",
            "--set",
            "env.time_budget=6",
            "--executor",
            "serial",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary) == ["agc-vln@altitude=30", "agc-vln@altitude=90"]
    records = [json.loads(x) for x in lines(out)]
    alts = sorted(r["config"]["env"]["uav_altitude"] for r in records)
    assert alts == [30.0, 90.0]
    assert {r["variant"]["value"] for r in records} == {30, 90}
    # variants of one method share the episode's seed (paired comparison)
    assert len({r["seed"] for r in records}) == 1
    assert "### agc-vln: altitude" in (out / "summary.md").read_text()
    pytest.importorskip("matplotlib")
    assert (out / "figures" / "ablation_altitude_agc-vln.png").is_file()


def test_ablate_backbone_needs_models(tmp_path, capsys):
    assert main(["ablate", "backbone", "--out", str(tmp_path / "b")]) == 2
    assert "--models" in capsys.readouterr().err


def test_ablate_search_sets_the_uav_sweep_and_refuses_unknown_ones(tmp_path, capsys):
    from agc_agents.bench.ablations import ablation_variants

    (v,) = ablation_variants("search", ["spiral"])
    assert v.suffix == "@search=spiral" and v.team_options == {"uav.search": "spiral"}
    assert [v.value for v in ablation_variants("search")] == ["none", "spiral", "lawnmower"]
    assert main(["ablate", "search", "--values", "zigzag", "--out", str(tmp_path / "s")]) == 2
    assert "zigzag" in capsys.readouterr().err and not (tmp_path / "s").exists()


def test_video_of_first_episode(tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    out = tmp_path / "vid"
    rc = main(
        [
            "bench",
            "--methods",
            "uav-3dspf",
            "--episodes",
            "0-1",
            "--runs",
            "1",
            "--video",
            "1",
            "--set",
            "env.time_budget=4",
            "--executor",
            "serial",
            "--no-progress",
            "--no-figures",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    videos = sorted((out / "videos").glob("*.mp4"))
    assert [v.name for v in videos] == ["uav-3dspf_000_r0.mp4"]
    frames = imageio.mimread(videos[0])
    assert len(frames) == 5  # t = 0, 1, 2, 3 s and the final state at 4 s
    assert frames[0].ndim == 3 and frames[0].std() > 5


def test_cache_then_replay(tmp_path):
    cache = tmp_path / "vlm.sqlite"
    common = [
        "bench",
        "--methods",
        "uav-3dspf",
        "--episodes",
        "0",
        "--runs",
        "1",
        "--set",
        "env.time_budget=8",
        "--executor",
        "serial",
        "--no-progress",
        "--no-figures",
    ]
    assert main([*common, "--cache", str(cache), "--out", str(tmp_path / "a")]) == 0
    assert main([*common, "--replay", str(cache), "--out", str(tmp_path / "b")]) == 0
    a = json.loads(lines(tmp_path / "a")[0])
    b = json.loads(lines(tmp_path / "b")[0])
    va, vb = a["agents"]["uav"].pop("vlm"), b["agents"]["uav"].pop("vlm")
    assert va["calls"] == vb["calls"] >= 1
    assert vb["cached"] == vb["calls"] and va["cached"] == 0  # every reply replayed
    assert a["agents"] == b["agents"] and a["localisations"] == b["localisations"]


def test_episodes_lists_the_suite(capsys):
    assert main(["episodes"]) == 0
    rows = capsys.readouterr().out.strip().splitlines()
    assert len(rows) == 50 and rows[0].split()[:2] == ["0", "town10hd_001"]


def test_serve_is_wired():
    proc = subprocess.Popen(
        [sys.executable, "-m", "agc_agents.cli", "serve", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        line = proc.stdout.readline()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    assert "http://127.0.0.1:" in line and "/v1" in line


def test_ablate_traffic_sweeps_the_density(tmp_path):
    from agc_agents.bench.ablations import ablation_variants

    variants = ablation_variants("traffic")
    assert [v.value for v in variants] == [0, "moderate", "heavy"]
    assert variants[0].env_options == {"traffic.cars": 0, "traffic.pedestrians": 0}
    assert [v.value for v in ablation_variants("traffic", ["light", "30"])] == ["light", 30]
    with pytest.raises(ValueError, match="traffic levels"):
        ablation_variants("traffic", ["rush hour"])
    out = tmp_path / "abl"
    args = ["ablate", "traffic", "--values", "0,heavy", "--episodes", "0", "--runs", "1"]
    args += ["--methods", "agc-vln,ugv-fpv"]
    args += ["--set", "env.time_budget=4", "--executor", "serial", "--no-progress"]
    assert main([*args, "--out", str(out)]) == 0
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    traffic = sorted((r["method"], r["config"]["env"]["traffic"]["cars"]) for r in records)
    assert traffic == [("agc-vln@traffic=0", 0), ("agc-vln@traffic=heavy", None),
                       ("ugv-fpv@traffic=0", 0), ("ugv-fpv@traffic=heavy", None)]  # fmt: skip
    used = {r["method"]: r["config"]["traffic"] for r in records}  # the density as run
    assert used["agc-vln@traffic=0"] == {"density": "moderate", "cars": 0, "pedestrians": 0,
                                         "source": "config"}  # fmt: skip
    assert used["agc-vln@traffic=heavy"]["density"] == "heavy"
    summary = (out / "summary.md").read_text()
    assert "### traffic: SR_joint of each method" in summary
    assert "| agc-vln@traffic=heavy | UGV |" in summary  # collisions by kind
    pytest.importorskip("matplotlib")
    assert (out / "figures" / "ablation_traffic.png").is_file()


def test_an_axis_is_one_registry_entry(monkeypatch, tmp_path, capsys):
    from agc_agents.bench import ablations

    levels = (ablations.Level("fine", {"dt": 0.02}), ablations.Level("coarse", {"dt": 0.1}))
    axis = ablations.Axis("step", "physics step", levels)
    monkeypatch.setitem(ablations.AXES, "step", axis)
    [fine, coarse] = ablations.ablation_variants("step")
    assert (fine.suffix, fine.env_options, coarse.value) == ("@step=fine", {"dt": 0.02}, "coarse")
    assert main(["ablate", "step", "--values", "medium", "--out", str(tmp_path / "s")]) == 2
    assert "step levels are fine, coarse" in capsys.readouterr().err
    with pytest.raises(ValueError, match="axis must be one of"):
        ablations.ablation_variants("weather")


def test_traffic_is_set_from_the_command_line(tmp_path, capsys):
    from agc_agents.cli import route_settings
    from agc_env.config import EnvConfig

    items = ["env.traffic.cars=12", "env.traffic.pedestrians=0", "env.traffic.density=heavy"]
    cfg = EnvConfig.from_dict(route_settings(items)["env"])
    assert (cfg.traffic.cars, cfg.traffic.pedestrians, cfg.traffic.density) == (12, 0, "heavy")
    assert main(["bench", "--set", "env.traffic.cars=-3", "--out", str(tmp_path / "t")]) == 2
    assert "traffic.cars" in capsys.readouterr().err
    assert not (tmp_path / "t" / "episodes.jsonl").exists()
