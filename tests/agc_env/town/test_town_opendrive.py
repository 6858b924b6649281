"""OpenDRIVE import: geometry primitives on synthetic roads, and Town10HD's numbers."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

import agc_env.town
from agc_env.town.model import rasterize_polygons
from agc_env.town.opendrive import OpenDriveError, parse_opendrive

DATA = Path(agc_env.town.__file__).resolve().parents[1] / "data"
DERIVED = (
    Path(__file__).resolve().parents[4] / "shared" / "maps" / "derived" / "town10hd_roads_mask.png"
)


def _xodr(geometry: str, length: float, lanes: str | None = None, extra: str = "") -> str:
    lanes = lanes or (
        '<laneSection s="0"><center><lane id="0" type="none"/></center>'
        '<right><lane id="-1" type="driving"><width sOffset="0" a="3.5" b="0" c="0" d="0"/>'
        "</lane></right></laneSection>"
    )
    return (
        f'<OpenDRIVE><road id="1" junction="-1" length="{length}">'
        f'<planView><geometry s="0" x="0" y="0" hdg="0" length="{length}">{geometry}'
        f"</geometry></planView><lanes>{lanes}</lanes>{extra}</road></OpenDRIVE>"
    )


def _reference_end(town) -> np.ndarray:
    """The reference line's end: the left boundary of the single right lane."""
    (lane,) = town.centerlines
    return lane.points


@pytest.fixture(scope="module")
def t10():
    return parse_opendrive(DATA / "Town10HD.xodr")


def test_arc_quarter_circle_ends_where_geometry_says():
    r = 20.0
    town = parse_opendrive(_xodr(f'<arc curvature="{1 / r}"/>', math.pi * r / 2))
    pts = _reference_end(town)
    # the lane centre is 1.75 m right of the reference line: radius r + 1.75
    assert np.allclose(pts[-1], [r + 1.75, r], atol=1e-6)
    assert np.allclose(np.hypot(pts[:, 0], pts[:, 1] - r), r + 1.75, atol=1e-6)


def test_sampling_adapts_to_curvature():
    straight = _reference_end(parse_opendrive(_xodr("<line/>", 50.0)))
    tight = _reference_end(parse_opendrive(_xodr('<arc curvature="0.125"/>', 12.0)))
    assert np.hypot(*np.diff(straight, axis=0).T).max() == pytest.approx(1.0)
    # 0.05 rad per step on an 8 m radius: 0.4 m along the reference line
    assert np.hypot(*np.diff(tight, axis=0).T).max() < 0.5


def test_spiral_with_constant_curvature_matches_the_arc():
    k, length = 0.04, 30.0
    arc = _reference_end(parse_opendrive(_xodr(f'<arc curvature="{k}"/>', length)))
    spiral = _reference_end(
        parse_opendrive(_xodr(f'<spiral curvStart="{k}" curvEnd="{k}"/>', length))
    )
    assert np.allclose(arc[-1], spiral[-1], atol=1e-3)


def test_clothoid_matches_fresnel_integration():
    c1, length = 0.05, 40.0
    town = parse_opendrive(_xodr(f'<spiral curvStart="0" curvEnd="{c1}"/>', length))
    pts = _reference_end(town)
    s = np.linspace(0.0, length, 200_001)
    theta = 0.5 * c1 / length * s**2
    ds = np.diff(s)
    mid = 0.5 * (theta[1:] + theta[:-1])
    end = np.array([np.sum(np.cos(mid) * ds), np.sum(np.sin(mid) * ds)])
    h = 0.5 * c1 * length
    expected = end + 1.75 * np.array([np.sin(h), -np.cos(h)])  # right of the reference line
    assert np.allclose(pts[-1], expected, atol=1e-3)


def test_param_poly3_normalized_and_arclength_agree():
    length = 25.0
    norm = _xodr(
        f'<paramPoly3 aU="0" bU="{length}" cU="0" dU="0" aV="0" bV="0" cV="0" dV="0" '
        'pRange="normalized"/>',
        length,
    )
    arcl = _xodr(
        '<paramPoly3 aU="0" bU="1" cU="0" dU="0" aV="0" bV="0" cV="0" dV="0" pRange="arcLength"/>',
        length,
    )
    a, b = _reference_end(parse_opendrive(norm)), _reference_end(parse_opendrive(arcl))
    assert np.allclose(a[-1], [length, -1.75], atol=1e-6)
    assert np.allclose(b[-1], [length, -1.75], atol=1e-6)


def test_poly3_follows_its_cubic():
    c, length = 0.01, 30.0
    town = parse_opendrive(_xodr(f'<poly3 a="0" b="0" c="{c}" d="0"/>', length))
    pts = _reference_end(town)
    # the reference point is 1.75 m left of the lane centre, along the curve's normal
    u = np.linspace(0, 20, 2001)
    arc = np.concatenate([[0], np.cumsum(np.hypot(np.diff(u), np.diff(c * u**2)))])
    u_end = np.interp(length, arc, u) if arc[-1] >= length else None
    if u_end is None:
        u = np.linspace(0, length, 4001)
        arc = np.concatenate([[0], np.cumsum(np.hypot(np.diff(u), np.diff(c * u**2)))])
        u_end = np.interp(length, arc, u)
    slope = 2 * c * u_end
    nrm = np.array([-slope, 1.0]) / math.hypot(1.0, slope)
    expected = np.array([u_end, c * u_end**2]) - 1.75 * nrm
    assert np.allclose(pts[-1], expected, atol=0.02)


def test_width_polynomial_lane_offset_and_sections():
    lanes = (
        '<laneOffset s="0" a="1.0" b="0" c="0" d="0"/>'
        '<laneSection s="0"><center><lane id="0" type="none"/></center>'
        '<left><lane id="1" type="sidewalk"><width sOffset="0" a="2" b="0" c="0" d="0"/></lane>'
        "</left>"
        '<right><lane id="-1" type="driving"><width sOffset="0" a="3" b="0.02" c="0" d="0"/>'
        '<width sOffset="50" a="4" b="0" c="0" d="0"/></lane></right></laneSection>'
        '<laneSection s="80"><center><lane id="0" type="none"/></center>'
        '<right><lane id="-1" type="driving"><width sOffset="0" a="3.5" b="0" c="0" d="0"/>'
        '</lane><lane id="-2" type="parking"><width sOffset="0" a="2" b="0" c="0" d="0"/>'
        "</lane></right></laneSection>"
    )
    town = parse_opendrive(_xodr("<line/>", 100.0, lanes))
    area = sum(abs(_area(p)) for p in town.lanes["driving"])
    # 0..50: 3 + 0.02 s; 50..80: 4; 80..100: 3.5
    assert area == pytest.approx(3 * 50 + 0.01 * 50**2 + 4 * 30 + 3.5 * 20, rel=1e-3)
    assert sum(abs(_area(p)) for p in town.lanes["shoulder"]) == pytest.approx(40, rel=1e-3)
    side = np.concatenate(town.lanes["sidewalk"])
    assert side[:, 1].min() == pytest.approx(1.0) and side[:, 1].max() == pytest.approx(3.0)
    first = next(c for c in town.centerlines if c.id == "1:0:-1")
    assert first.points[0, 1] == pytest.approx(1.0 - 1.5)  # offset 1, half of width 3
    assert first.successors == ("1:1:-1",) or first.successors == ()
    assert all(c.direction == 1 for c in town.centerlines)  # right lanes run forward


def test_lane_borders_instead_of_widths():
    lanes = (
        '<laneSection s="0"><center><lane id="0" type="none"/></center><right>'
        '<lane id="-1" type="driving"><border sOffset="0" a="3" b="0.01" c="0" d="0"/></lane>'
        '<lane id="-2" type="sidewalk"><border sOffset="0" a="6" b="0" c="0" d="0"/></lane>'
        "</right></laneSection>"
    )
    town = parse_opendrive(_xodr("<line/>", 40.0, lanes))
    assert sum(abs(_area(p)) for p in town.lanes["driving"]) == pytest.approx(3 * 40 + 0.005 * 1600)
    walk = np.concatenate(town.lanes["sidewalk"])
    assert walk[:, 1].min() == pytest.approx(-6.0)


def _area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_crosswalk_object_outline_in_road_frame():
    obj = (
        '<objects><object id="9" type="crosswalk" s="10" t="-2" hdg="0.0">'
        '<outline><cornerLocal u="-1" v="-3"/><cornerLocal u="1" v="-3"/>'
        '<cornerLocal u="1" v="3"/><cornerLocal u="-1" v="3"/></outline></object></objects>'
    )
    town = parse_opendrive(_xodr("<line/>", 30.0, extra=obj))
    (cw,) = town.crosswalks
    assert np.allclose(np.sort(cw[:, 0]), [9, 9, 11, 11])
    assert np.allclose(np.sort(cw[:, 1]), [-5, -5, 1, 1])
    assert _area(cw) > 0


@pytest.mark.parametrize(
    "text, needle",
    [
        ("<OpenDRIVE><road", "well-formed"),
        ("<NotDrive/>", "root element"),
        ('<OpenDRIVE><road id="7" length="5"><planView/></road></OpenDRIVE>', "road 7"),
        (_xodr('<clothoid a="1"/>', 10.0), "clothoid"),
        (_xodr('<arc curvature="x"/>', 10.0), "non-numeric"),
        (
            _xodr(
                "<line/>", 10.0, '<laneSection s="0"><right><lane id="a"/></right></laneSection>'
            ),
            "road 1",
        ),
    ],
)
def test_malformed_documents_raise_clear_errors(text, needle):
    with pytest.raises(OpenDriveError, match=needle):
        parse_opendrive(text)


def test_a_string_is_the_document_never_a_file_name():
    with pytest.raises(OpenDriveError, match="not well-formed"):
        parse_opendrive(str(DATA / "Town10HD.xodr"))
    with pytest.raises(OpenDriveError, match="empty"):
        parse_opendrive("  ")


def test_unreadable_path_names_the_file(tmp_path):
    missing = tmp_path / "nope.xodr"
    with pytest.raises(OpenDriveError, match="nope.xodr"):
        parse_opendrive(missing)


def test_town10hd_driving_area_and_extent(t10):
    assert t10.surface_area("driving") == pytest.approx(17182.0, rel=0.01)
    rows, cols = np.nonzero(t10.surface_mask("driving"))
    res = t10.MASK_RESOLUTION
    assert (cols.max() - cols.min() + 1) * res == pytest.approx(228.0, abs=2.0)
    assert (rows.max() - rows.min() + 1) * res == pytest.approx(213.0, abs=2.0)


@pytest.mark.skipif(not DERIVED.exists(), reason="derived Town10HD mask not available")
def test_town10hd_driving_mask_matches_the_derived_mask(t10):
    ref = cv2.imread(str(DERIVED), cv2.IMREAD_GRAYSCALE) > 127
    mine = rasterize_polygons(
        t10.lanes["driving"], -134.9800981060377, 89.1156249024979, 0.5, ref.shape
    )
    iou = (mine & ref).sum() / (mine | ref).sum()
    assert iou > 0.9


def test_town10hd_junctions_crosswalks_and_lanes(t10):
    assert len(t10.junctions) == 9
    names = sorted(lm.description for lm in t10.landmarks if lm.kind == "junction")
    assert len(names) == 9
    assert sum("four-way" in n for n in names) == 1
    assert sum("T-junction" in n for n in names) == 8
    assert len(t10.crosswalks) == 16
    assert all(_area(j) > 0 for j in t10.junctions)
    # each junction hull holds its connecting lanes' centreline points
    inside = [
        any(
            cv2.pointPolygonTest(
                j.astype(np.float32), tuple(map(float, c.points[len(c.points) // 2])), False
            )
            >= 0
            for j in t10.junctions
        )
        for c in t10.centerlines
        if c.junction
    ]
    assert inside and all(inside)
    directions = {c.direction for c in t10.centerlines}
    assert directions == {1, -1}
    linked = [c for c in t10.centerlines if c.successors and c.predecessors]
    assert len(linked) > 0.8 * len(t10.centerlines)
    ids = {c.id for c in t10.centerlines}
    assert all(s in ids for c in t10.centerlines for s in c.successors)


def test_town10hd_markings(t10):
    styles = {(m.style, m.color) for m in t10.markings}
    assert {("dashed", "white"), ("solid", "white"), ("double", "yellow")} <= styles
    # no paint inside junctions: marking midpoints stay out of the junction hulls (allow a
    # few that end on a hull's edge)
    mids = [m.points[len(m.points) // 2] for m in t10.markings]
    in_junction = sum(
        any(
            cv2.pointPolygonTest(j.astype(np.float32), tuple(map(float, p)), True) > 1.0
            for j in t10.junctions
        )
        for p in mids
    )
    assert in_junction <= 0.05 * len(mids)
