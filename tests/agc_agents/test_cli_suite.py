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
