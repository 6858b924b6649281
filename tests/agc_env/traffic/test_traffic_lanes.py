"""The lane network: links, dead ends, neighbours, junction conflicts, intrusions."""

import math

import numpy as np

from agc_env.traffic.lanes import CORRIDOR


def test_lanes_join_end_to_start(lanes):
    p = lanes.paths
    for a, succ in enumerate(lanes.successors):
        end = p.points[a][-1]
        for b in succ:
            assert np.hypot(*(p.points[b][0] - end)) <= 1.5


def test_live_lanes_never_lead_into_a_dead_end(lanes):
    live = lanes.live()
    assert live.sum() > 0.8 * len(lanes)
    for a in np.nonzero(live)[0]:
        assert any(live[b] for b in lanes.successors[a])


def test_blocking_a_lane_closes_the_lanes_that_only_lead_into_it(lanes):
    lane = int(np.argmax(lanes.length * ~lanes.junction))
    live = lanes.live(blocked=[lane])
    assert not live[lane]
    for a in np.nonzero(live)[0]:
        assert any(live[b] for b in lanes.successors[a])


def test_neighbours_are_mutual_side_by_side_and_same_way(lanes):
    assert (lanes.left >= 0).sum() > 0
    p = lanes.paths
    for a in np.nonzero(lanes.left >= 0)[0]:
        b = int(lanes.left[a])
        assert lanes.right[b] == a
        x, y, h = p.pose(np.array([a]), np.array([p.length[a] / 2]))
        _, _, lateral, heading, _ = p.project(
            (x[0], y[0]), np.arange(p.offset[b], p.offset[b + 1] - 1)
        )
        i = int(np.argmin(np.abs(lateral)))
        assert lateral[i] < 0  # a lies to the right of its left neighbour
        assert abs((heading[i] - h[0] + math.pi) % (2 * math.pi) - math.pi) < math.radians(20)


def test_beside_is_the_point_across_on_the_neighbour_lane(lanes):
    """A car changing lane keeps its place: the arc length beside it on the neighbour is
    one lane spacing across, also where the two lanes differ in length (curves)."""
    pairs = [(a, int(b)) for a in range(len(lanes)) for b in (lanes.left[a], lanes.right[a])
             if b >= 0]  # fmt: skip
    assert pairs
    worst = 0.0
    for a, b in pairs:
        s = np.linspace(2.0, lanes.length[a] - 2.0, 12)
        xa, ya, _ = lanes.paths.pose(np.full(len(s), a), s)
        xb, yb, _ = lanes.paths.pose(np.full(len(s), b), lanes.beside(a, b, s))
        spacing = (lanes.width[a] + lanes.width[b]) / 2
        worst = max(worst, float(np.abs(np.hypot(xb - xa, yb - ya) - spacing).max()))
    assert worst < 0.5


def test_junction_conflicts_are_mutual_and_end_along_the_lane(lanes):
    c = lanes.conflicts
    assert c.any() and (c == c.T).all() and not c.diagonal().any()
    assert not c[~lanes.junction].any()
    for a in np.nonzero(c.any(axis=1))[0][:20].tolist():
        everything = lanes.conflict_bits[a]
        assert lanes.conflict_until(a, -1.0) == everything
        assert lanes.conflict_until(a, lanes.length[a] + 2.0) == 0


def test_a_box_on_a_lane_intrudes_it_and_a_box_off_road_nothing(lanes, town):
    lane = int(np.argmax(lanes.length * ~lanes.junction))
    s = lanes.length[lane] / 2
    x, y, h = lanes.paths.pose(np.array([lane]), np.array([s]))
    hits = lanes.intrusions(float(x[0]), float(y[0]), float(h[0]), 4.0, 1.8)
    a, b, heading = hits[lane]
    assert abs((heading - h[0] + math.pi) % (2 * math.pi) - math.pi) < 0.2
    assert a < s < b and b - a < 4.0 + 2 * CORRIDOR
    x0, y0, _, _ = town.bounds
    assert lanes.intrusions(x0 + 1.0, y0 + 1.0, 0.0, 4.0, 1.8) == {}


def test_every_crosswalk_crosses_lanes(lanes, town):
    for cw in town.crosswalks:
        spans = lanes.crossings(cw)
        assert spans and all(0.0 <= a <= b <= lanes.length[k] for k, a, b in spans)
