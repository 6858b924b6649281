"""A user's own team: register_team, module:function factories, installed entry points,
plain functions as policies, and the same through `agc-vln bench --methods`."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from agc_agents import Team, list_teams, make_team, register_team
from agc_agents.cli import main
from agc_agents.policy import Park
from agc_agents.team import check_team_options

MODULE = textwrap.dedent(
    """
    import numpy as np

    def hover(observation, info):
        return np.zeros(4, np.float32)

    def not_a_team(vlm=None):
        return 42

    def make(vlm=None, throttle=0.5):
        def drive(observation, info):
            return np.array([float(throttle), 0.0, 0.0], np.float32)
        return {"uav": hover, "ugv": drive}
    """
)


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_teams_mod.py").write_text(MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "my_teams_mod:make"


def test_team_takes_plain_functions_and_objects_without_reset():
    class ActOnly:
        def act(self, observation, info):
            return np.zeros(4)

    team = Team({"uav": ActOnly(), "ugv": lambda obs, info: [0.2, 0.0, 0.0]})
    team.reset({"uav": {}, "ugv": {}})
    actions = team.act({"uav": {}, "ugv": {}}, {})
    assert actions["ugv"].dtype == np.float32 and actions["ugv"][0] == pytest.approx(0.2)
    assert team.active_agents == ("uav", "ugv")
    assert team.episode_log()["ugv"] == {
        "policy": "test_team_takes_plain_functions_and_objects_without_reset.<locals>.<lambda>"
    }
    with pytest.raises(TypeError, match="'ugv' must be callable"):
        Team({"ugv": 3})


def test_register_team(user_module):
    from my_teams_mod import make

    register_team("my-team", make, replace=True)
    assert "my-team" in list_teams()
    team = make_team("my-team", throttle=0.3)
    assert isinstance(team, Team) and team.name == "my-team"
    assert team.act({"ugv": {}}, {})["ugv"][0] == pytest.approx(0.3)
    for bad in ("", "a,b", "x@y", "with space"):
        with pytest.raises(ValueError, match="team name"):
            register_team(bad, make)
    with pytest.raises(ValueError, match="built-in"):
        register_team("agc-vln", make)
    with pytest.raises(ValueError, match="already registered"):
        register_team("my-team", lambda vlm=None: {})
    with pytest.raises(TypeError, match="callable"):
        register_team("other", 42)


def test_module_function_names_and_their_checks(user_module):
    team = make_team(user_module, throttle=0.7)
    assert team.act({"ugv": {}}, {})["ugv"][0] == pytest.approx(0.7)
    check_team_options(user_module, {"throttle": 1})
    with pytest.raises(ValueError, match="does not take options"):
        check_team_options(user_module, {"speed": 1})
    with pytest.raises(ValueError, match="has no"):
        make_team("my_teams_mod:nothing")
    with pytest.raises(TypeError, match="neither a team"):
        make_team("my_teams_mod:not_a_team")


def test_installed_entry_point(tmp_path, monkeypatch, user_module):
    dist = tmp_path / "my_teams_pkg-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-teams-pkg\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[agc_vln.teams]\nep-team = my_teams_mod:make\n")
    assert "ep-team" in list_teams()
    assert make_team("ep-team", throttle=0.1).act({"ugv": {}}, {})["ugv"][0] == pytest.approx(0.1)


def test_bench_runs_a_module_function_team_in_worker_processes(tmp_path, user_module):
    out = tmp_path / "run"
    argv = ["bench", "--methods", f"{user_module},uav-3dspf", "--episodes", "0-1", "--runs", "1"]
    argv += ["--set", "team.throttle=0.4", "--methods", user_module]  # last --methods wins
    argv += ["--set", "env.time_budget=5", "--workers", "2", "--executor", "processes"]
    assert main([*argv, "--no-progress", "--no-figures", "--out", str(out)]) == 0
    records = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert sorted(r["episode"] for r in records) == [0, 1]
    for r in records:
        assert r["status"] == "ok", r.get("error")
        assert r["method"] == r["team"] == user_module
        assert r["agents"]["ugv"]["active"] and r["agents"]["ugv"]["path_length"] > 1.0
    assert (
        main(
            [
                "bench",
                "--methods",
                user_module,
                "--set",
                "team.speed=1",
                "--out",
                str(tmp_path / "bad"),
            ]
        )
        == 2
    )
    assert not (tmp_path / "bad").exists()


def test_idle_policies_are_not_active():
    assert Team({"uav": lambda o, i: np.zeros(4), "ugv": Park()}).active_agents == ("uav",)
