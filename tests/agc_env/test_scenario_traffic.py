"""A suite's traffic density: the suite file's field, its round trip, the env using it,
an explicit config winning, and suite files without the field."""

from __future__ import annotations

import dataclasses
import json

import pytest

import agc_env
from agc_env import load_suite
from agc_env.config import EnvConfig, TrafficConfig
from agc_env.scenario import SuiteError, SuiteTraffic, builtin_suites, save_suite
from agc_env.simulation import Simulation
from agc_env.traffic import episode_traffic, traffic_counts


@pytest.fixture(scope="module")
def tasks():
    return load_suite("town10hd")[:3]


def test_the_field_round_trips_through_a_suite_file(tasks, tmp_path):
    light = [dataclasses.replace(s, traffic=SuiteTraffic("light")) for s in tasks]
    save_suite(light, tmp_path / "light.json")
    data = json.loads((tmp_path / "light.json").read_text())
    assert data["traffic"] == {"density": "light"}  # once per file,
    assert all("traffic" not in d for d in data["scenarios"])  # not per scenario
    back = load_suite(str(tmp_path / "light.json"))
    assert [b.traffic for b in back] == [SuiteTraffic("light")] * 3
    assert [b.to_dict() for b in back] == [s.to_dict() for s in light]
    mixed = [light[0], dataclasses.replace(tasks[1], traffic=SuiteTraffic("heavy", cars=4))]
    save_suite(mixed, tmp_path / "mixed.json")
    assert "traffic" not in json.loads((tmp_path / "mixed.json").read_text())
    assert [b.traffic for b in load_suite(str(tmp_path / "mixed.json"))] == [
        SuiteTraffic("light"),
        SuiteTraffic("heavy", cars=4),
    ]


def test_suite_files_without_the_field_load_as_before(tasks, tmp_path):
    path = tmp_path / "old.json"
    save_suite([dataclasses.replace(s, traffic=None) for s in tasks], path)
    data = json.loads(path.read_text())
    assert "traffic" not in data and all("traffic" not in d for d in data["scenarios"])
    back = load_suite(str(path))
    assert all(b.traffic is None for b in back)
    sim = Simulation(back[0])
    assert sim.config.traffic.density == "moderate" and sim.traffic_source == "default"
    assert sim.traffic_counts == (31, 30)


def test_shipped_suites_carry_a_density_fit_for_their_town():
    want = {"town01-easy": "light", "town01-medium": "light"}  # rural-ish: docs/env.md
    want |= {n: "moderate" for n in ("town10hd", "town10hd-medium", "town10hd-hard")}
    for name, path in builtin_suites().items():
        data = json.loads(path.read_text())
        assert data["traffic"]["density"] == want[name], name
        assert {s.traffic.density for s in load_suite(name)} == {want[name]}


def test_bad_traffic_fields_are_clear_errors(tasks, tmp_path):
    with pytest.raises(SuiteError, match="bad suite traffic"):
        SuiteTraffic("rush hour")
    with pytest.raises(SuiteError, match="bad suite traffic"):
        SuiteTraffic.from_dict({"density": "light", "trams": 3})
    path = tmp_path / "bad.json"
    save_suite(list(tasks), path)
    data = json.loads(path.read_text())
    data["traffic"] = {"density": "light", "cars": -2}
    path.write_text(json.dumps(data))
    with pytest.raises(SuiteError, match="bad.json.*cars"):
        load_suite(str(path))
    assert SuiteTraffic.parse("Light") == SuiteTraffic("light")
    assert SuiteTraffic.parse("12") == SuiteTraffic("moderate", 12, 12)
    assert SuiteTraffic.parse("12,3") == SuiteTraffic("moderate", 12, 3)
    with pytest.raises(SuiteError, match="CARS,PEDESTRIANS"):
        SuiteTraffic.parse("lots")


def test_the_env_uses_the_suites_density_and_an_explicit_setting_wins(tasks, tmp_path):
    path = tmp_path / "light.json"
    save_suite([dataclasses.replace(s, traffic=SuiteTraffic("light")) for s in tasks], path)
    town = agc_env.load_town("town10hd")
    light = traffic_counts(TrafficConfig(density="light"), town)
    heavy = traffic_counts(TrafficConfig(density="heavy"), town)
    assert light == (12, 10) and light != (31, 30)
    env = agc_env.parallel_env(suite=str(path), appearance="fixed")
    _, infos = env.reset(seed=3)
    assert infos["ugv"]["traffic"] == {"density": "light", "cars": 12, "pedestrians": 10,
                                       "source": "suite"}  # fmt: skip
    traffic = env.unwrapped.sim.traffic
    assert (traffic.n_cars - len(traffic.fleet.spots), traffic.n_peds) == light
    cases = {  # the config's settings -> (density, counts, source)
        "traffic.density=heavy": ({"traffic.density": "heavy"}, "heavy", heavy, "config"),
        "density=moderate": ({"traffic.density": "moderate"}, "moderate", (31, 30), "config"),
        "traffic.cars=5": ({"traffic.cars": 5}, "light", (5, light[1]), "suite"),
        "both counts": ({"traffic.cars": 0, "traffic.pedestrians": 0}, "light", (0, 0), "config"),
    }
    for name, (overrides, density, counts, source) in cases.items():
        env = agc_env.parallel_env(suite=str(path), config_overrides=overrides)
        sim = env.unwrapped.sim
        got = (sim.config.traffic.density, sim.traffic_counts, sim.traffic_source)
        assert got == (density, counts, source), name
    # the rule itself, for a suite that fixes counts
    suite = SuiteTraffic("heavy", cars=4, pedestrians=9)
    assert episode_traffic(TrafficConfig(), suite)[0] == TrafficConfig("heavy", 4, 9)
    assert episode_traffic(TrafficConfig(pedestrians=1), suite)[0] == TrafficConfig("heavy", 4, 1)
    assert episode_traffic(TrafficConfig("light"), suite) == (TrafficConfig("light"), "config")
    assert EnvConfig().traffic.density is None  # unset: the suite decides
