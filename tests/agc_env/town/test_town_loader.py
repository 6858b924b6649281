"""load_town: names, paths, procedural specs, caching and errors."""

from __future__ import annotations

import pytest

from agc_env.town import Town, TownLoadError, TownLoadWarning, load_town
from agc_env.town.loader import packaged_path

TOWN01 = packaged_path("Town01.xodr")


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


def test_town01_by_name_and_from_a_path():
    assert load_town("Town01").name == "Town01"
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
    src = TOWN01
    path = tmp_path / "t.xodr"
    path.write_bytes(src.read_bytes())
    first = load_town(str(path))
    assert load_town(str(path)) is first
    path.write_text("not xml")
    with pytest.raises(TownLoadError):
        load_town(str(path))


def test_a_file_is_read_as_xml_never_as_the_path_it_holds(tmp_path):
    pointer = tmp_path / "pointer.xodr"
    pointer.write_text(str(TOWN01) + "\n")  # a valid map's path as the file's text
    with pytest.raises(TownLoadError, match="pointer.xodr.*not an XML document"):
        load_town(pointer)
    zero = tmp_path / "zero.xodr"
    zero.write_text("/dev/zero")
    with pytest.raises(TownLoadError, match="zero.xodr.*not an XML document"):
        load_town(zero)


@pytest.mark.parametrize("content", [b"", b"  \n\t ", b"\x00\x01\x02binary", b"PK\x03\x04zip"])
def test_empty_or_non_xml_files_name_the_file(tmp_path, content):
    path = tmp_path / "bad map.xodr"
    path.write_bytes(content)
    with pytest.raises(TownLoadError, match="bad map.xodr: (the file is empty|not an XML)"):
        load_town(path)


def test_devices_and_folders_are_refused_without_reading(tmp_path):
    for target in ("/dev/zero", tmp_path):
        with pytest.raises(TownLoadError, match="not a regular file"):
            load_town(target)


_ROAD = (
    '<road id="{rid}" junction="-1" length="40"><planView>'
    '<geometry s="0" x="0" y="{y}" hdg="0" length="40"><line/></geometry></planView>'
    '<lanes><laneSection s="0"><center><lane id="0" type="none"/></center><right>'
    '<lane id="-1" type="driving"><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane>'
    '<lane id="-2" type="{outer}"><width sOffset="0" a="2" b="0" c="0" d="0"/></lane>'
    "</right></laneSection></lanes></road>"
)


def test_load_report_counts_kept_and_dropped_lanes_and_warns(tmp_path, recwarn):
    path = tmp_path / "two_roads.xodr"
    roads = _ROAD.format(rid=1, y=0, outer="none") + _ROAD.format(rid=2, y=30, outer="sidewalk")
    path.write_text(f"<OpenDRIVE>{roads}</OpenDRIVE>")
    want = r"two_roads.xodr: dropped 1 lanes.*'none'.*80 m2, 28.6 % of the driving area"
    with pytest.warns(TownLoadWarning, match=want):
        town = load_town(path)
    report = town.report
    assert report.roads == 2 and report.junctions == 0
    assert report.lanes_kept == {"driving": 2, "sidewalk": 1}
    assert report.lanes_dropped == {"none": 1}
    assert report.dropped_area == pytest.approx(80.0)
    assert report.driving_area == pytest.approx(2 * 40 * 3.5, rel=0.02)
    assert "lanes dropped: none 1 (80 m2)" in report.summary()
    # once per process and map file: another dressing of it is another town, no warning
    recwarn.clear()
    again = load_town(path, seed=1)
    assert again is not town and again.report.lanes_dropped == {"none": 1}
    assert not [w for w in recwarn if issubclass(w.category, TownLoadWarning)]


def test_only_dropped_lanes_that_may_matter_warn(tmp_path):
    # Town10HD's two 'none' lanes, at its roads' edges, are 1.7 % of its driving area:
    # listed, not warned of
    report = load_town("town10hd").report
    assert report.lanes_dropped == {"none": 2} and report.warnings == []
    assert "lanes dropped: none 2 (295 m2)" in report.summary()
    # a lane type the import does not know is warned of whatever its size
    path = tmp_path / "vendor.xodr"
    roads = _ROAD.format(rid=1, y=0, outer="sidewalk").replace(
        '<lane id="-2" type="sidewalk"><width sOffset="0" a="2"',
        '<lane id="-2" type="vendorlane"><width sOffset="0" a="0.1"',
    )
    path.write_text(f"<OpenDRIVE>{roads}</OpenDRIVE>")
    with pytest.warns(TownLoadWarning, match=r"1 'vendorlane'; 4 m2"):
        load_town(path)


def test_a_map_that_drops_nothing_loads_without_warning(tmp_path, recwarn):
    path = tmp_path / "clean.xodr"
    path.write_text(f"<OpenDRIVE>{_ROAD.format(rid=1, y=0, outer='shoulder')}</OpenDRIVE>")
    town = load_town(path)
    assert town.report.lanes_dropped == {} and town.report.warnings == []
    assert not [w for w in recwarn if issubclass(w.category, TownLoadWarning)]


def _fresh_process_caches():
    from agc_env.town import loader

    loader._from_file.cache_clear()
    loader._procedural.cache_clear()


def test_towns_are_built_once_per_machine_through_the_disk_cache(tmp_path, monkeypatch):
    from agc_env.town import loader

    monkeypatch.setenv("AGC_VLN_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "two.xodr"
    roads = _ROAD.format(rid=1, y=0, outer="sidewalk") + _ROAD.format(rid=2, y=60, outer="shoulder")
    path.write_text(f"<OpenDRIVE>{roads}</OpenDRIVE>")
    _fresh_process_caches()
    first = load_town(path)
    assert list((tmp_path / "cache" / "towns").glob("*.pkl"))

    def no_build(*args, **kwargs):
        raise AssertionError("built again instead of read from the disk cache")

    monkeypatch.setattr(loader, "dress_town", no_build)
    _fresh_process_caches()  # as a new bench worker would start
    again = load_town(path)
    assert again is not first and again.source == first.source
    assert [b.height for b in again.buildings] == [b.height for b in first.buildings]
    assert again.is_drivable(10.0, -1.75) and again.report == first.report
    # the same map at another path is the same entry; another dressing seed is not
    copy = tmp_path / "elsewhere.xodr"
    copy.write_bytes(path.read_bytes())
    assert load_town(copy).source == str(copy.resolve())
    with pytest.raises(AssertionError, match="built again"):
        load_town(path, seed=1)


def test_an_unreadable_cache_entry_is_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("AGC_VLN_CACHE", str(tmp_path))
    _fresh_process_caches()
    town = load_town("procedural:5:2x2")
    (entry,) = (tmp_path / "towns").glob("*.pkl")
    entry.write_bytes(b"\x80\x05garbage")
    _fresh_process_caches()
    with pytest.warns(TownLoadWarning, match="unreadable town cache entry"):
        again = load_town("procedural:5:2x2")
    assert len(again.buildings) == len(town.buildings)
    assert entry.read_bytes()[:2] != b"\x80\x05g"  # rewritten


def test_disk_cache_off(tmp_path, monkeypatch):
    monkeypatch.setenv("AGC_VLN_CACHE", "off")
    _fresh_process_caches()
    assert load_town("procedural:5:2x2").name == "procedural-5"
    assert not list(tmp_path.iterdir())


def test_procedural_size_spec():
    small = load_town("procedural:4:2x2")
    assert small is load_town("procedural:4:2X2")
    assert small.report.driving_area < load_town("procedural:4").report.driving_area
    with pytest.raises(TownLoadError, match="COLSxROWS"):
        load_town("procedural:4:0x2")
