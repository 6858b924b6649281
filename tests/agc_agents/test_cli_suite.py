"""`agc-vln suite make`: a suite file from the command line, bad knobs refused."""

import json

from agc_agents.cli import main
from agc_env import load_suite


def test_suite_make_writes_a_loadable_suite(tmp_path, capsys):
    out = tmp_path / "s.json"
    argv = ["suite", "make", "procedural:4:2x2", "--difficulty", "easy", "-n", "2"]
    assert main([*argv, "--seed", "3", "--set", "cars=[0,1]", "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["generator"]["knobs"]["cars"] == [0, 1] and data["generator"]["seed"] == 3
    suite = load_suite(str(out))
    assert len(suite) == 2 and all(len(s.distractors) >= 1 for s in suite)


def test_suite_make_refuses_bad_knobs(tmp_path, capsys):
    out = tmp_path / "s.json"
    argv = ["suite", "make", "procedural:4:2x2", "--set", "nope=1", "--out", str(out)]
    assert main(argv) == 2
    assert "unknown task knobs" in capsys.readouterr().err and not out.exists()


def test_suite_make_stores_the_traffic_density(tmp_path, capsys):
    argv = ["suite", "make", "procedural:4:2x2", "-n", "2", "--seed", "3", "--name", "s"]
    plain, light = tmp_path / "plain.json", tmp_path / "light.json"
    assert main([*argv, "--out", str(plain)]) == 0
    assert main([*argv, "--traffic", "light", "--out", str(light)]) == 0
    assert "traffic {'density': 'light'}" in capsys.readouterr().out
    data = json.loads(light.read_text())
    assert data["traffic"] == {"density": "light"} and "traffic" not in json.loads(
        plain.read_text()
    )
    same = [s.to_dict() for s in load_suite(str(plain))]  # the tasks are the same
    assert [{**s.to_dict(), "traffic": None} for s in load_suite(str(light))] == [
        {**d, "traffic": None} for d in same
    ]
    assert main([*argv, "--traffic", "rush", "--out", str(tmp_path / "x.json")]) == 2
    assert "bad traffic 'rush'" in capsys.readouterr().err
