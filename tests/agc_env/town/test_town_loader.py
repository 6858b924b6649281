"""load_town: names, paths, procedural specs, caching and errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from agc_env.town import Town, TownLoadError, load_town

TOWN01 = Path(__file__).resolve().parents[4] / "shared" / "maps" / "carla_xodr" / "Town01.xodr"


def test_packaged_town10hd_by_any_case_is_one_cached_town():
    a = load_town()
    assert isinstance(a, Town) and a.name == "Town10HD"
    assert load_town("Town10HD") is a and load_town(" TOWN10HD ") is a
    assert load_town("town10hd", seed=0) is a
    assert a.buildings and a.graph.edges


def test_dressing_seed_gives_another_dressing_of_the_same_roads():
    a, b = load_town("town10hd"), load_town("town10hd", seed=5)
    assert a is not b
    assert a.lanes is not b.lanes and len(a.lanes["driving"]) == len(b.lanes["driving"])
    assert [x.height for x in a.buildings] != [x.height for x in b.buildings]


def test_procedural_specs():
    a = load_town("procedural:2")
    assert a is load_town("procedural", seed=2) is load_town("Procedural: 2")
    assert load_town("procedural").name == "procedural-0"
    with pytest.raises(TownLoadError, match="integer"):
        load_town("procedural:x")


@pytest.mark.skipif(not TOWN01.exists(), reason="Town01.xodr not available")
def test_town01_from_a_path():
    town = load_town(str(TOWN01))
    assert town.name == "Town01" and town.source == str(TOWN01.resolve())
    assert len(town.junctions) == 12
    assert 15_000 < town.surface_area("driving") < 40_000
    assert town.buildings and town.trees
    assert load_town(TOWN01) is town


def test_unknown_name_and_missing_file(tmp_path):
    with pytest.raises(TownLoadError, match="no such map"):
        load_town("town99")
    with pytest.raises(TownLoadError, match="missing.xodr"):
        load_town(str(tmp_path / "missing.xodr"))


def test_malformed_map_names_file_and_problem(tmp_path):
    bad = tmp_path / "broken.xodr"
    bad.write_text("<OpenDRIVE><road id='1' length='10'><planView>")
    with pytest.raises(TownLoadError) as info:
        load_town(str(bad))
    assert "broken.xodr" in str(info.value) and "well-formed" in str(info.value)
    assert isinstance(info.value, ValueError)
    empty = tmp_path / "empty.xodr"
    empty.write_text("<OpenDRIVE></OpenDRIVE>")
    with pytest.raises(TownLoadError, match="empty.xodr.*no roads"):
        load_town(str(empty))


def test_changed_file_is_reloaded(tmp_path):
    src = TOWN01 if TOWN01.exists() else None
    if src is None:
        pytest.skip("Town01.xodr not available")
    path = tmp_path / "t.xodr"
    path.write_bytes(src.read_bytes())
    first = load_town(str(path))
    assert load_town(str(path)) is first
    path.write_text("not xml")
    with pytest.raises(TownLoadError):
        load_town(str(path))
