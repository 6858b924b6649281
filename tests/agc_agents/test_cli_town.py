"""`agc-vln town`: a town's load report from the command line."""

from agc_agents.cli import main


def test_town_prints_the_load_report(capsys):
    assert main(["town", "town10hd"]) == 0
    out = capsys.readouterr().out
    assert "108 roads, 9 junctions" in out and "lanes dropped: none 2 (295 m2)" in out
    assert "warning" not in out


def test_town_refuses_an_unknown_map(capsys):
    assert main(["town", "no-such-town"]) == 2
    assert "no such map file" in capsys.readouterr().err
