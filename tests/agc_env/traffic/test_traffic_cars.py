"""Moving cars: spawning, a long run without overlaps or leaving the road, the UGV as a
leader, parking turnover, determinism."""

from dataclasses import dataclass

import numpy as np
import pytest
from traffic_checks import Footprints, any_overlap, box_corners, boxes_overlap

from agc_env.scenario import Scenario, get_scenario
from agc_env.seeding import stream
from agc_env.town import Town, load_town
from agc_env.traffic import Box, Fleet, LaneNetwork
from agc_env.traffic.cars import DRIVING, PARKED


def fleet_corners(f):
    return [box_corners(f.x[i], f.y[i], f.yaw[i], f.length[i], f.width[i]) for i in range(f.n)]


def make_fleet(town, lanes, scenario, ugv_start, seed=0, n=40, **kw):
    return Fleet(lanes, stream(seed, "traffic"), n, statics=list(scenario.vehicles),
                 avoid=ugv_start, **kw)  # fmt: skip


@dataclass
class LongRun:
    town: Town
    scenario: Scenario
    fleet: Fleet
    frames: list  # per update: (corners of every car, their states)
    odometer: np.ndarray


# the published pairs' first episode, and a generated one whose target and distractors
# stand at the kerb between the town's parked cars
@pytest.fixture(scope="module", params=[("town10hd", 0), ("town10hd-medium", 2)], ids=str)
def long_run(request):
    """A fleet with parking turnover, driven 180 s at 1 Hz around a parked UGV; the
    corners of every car after every update."""
    scenario = get_scenario(*request.param)
    town = load_town(scenario.town)
    ugv = Box(*scenario.ugv_start, 3.9, 1.8)
    f = make_fleet(town, LaneNetwork.for_town(town), scenario, ugv, parked=town.parked,
                   turnover=1.0, horizon=120.0)  # fmt: skip
    frames = [(fleet_corners(f), f.state.copy())]
    odometer = np.zeros(f.n)
    for _ in range(180):
        s0 = f.s.copy()
        f.update(1.0, ugv)
        odometer += np.maximum(f.s - s0, 0.0)
        frames.append((fleet_corners(f), f.state.copy()))
    return LongRun(town, scenario, f, frames, odometer)


def test_cars_spawn_clear_of_everything(town, lanes, scenario, ugv_start):
    f = make_fleet(town, lanes, scenario, ugv_start, n=60)
    quads = fleet_corners(f)
    assert (f.state == DRIVING).sum() == 60
    assert any_overlap(quads) is None
    ugv = box_corners(ugv_start.x, ugv_start.y, ugv_start.yaw, ugv_start.length + 4.0, 4.0)
    for q in quads:
        assert not boxes_overlap(q, ugv)
        assert not any(boxes_overlap(q, v.corners()) for v in scenario.vehicles)
        assert town.on_surface(np.vstack([q, q.mean(axis=0)]), "driving").all()


def test_a_long_run_never_overlaps_leaves_the_road_or_enters_anything(long_run):
    """Also while cars pull out of and into the kerbside spots between the scenario's
    vehicles: no corner over the kerb, none into a truck."""
    town, f, odometer = long_run.town, long_run.fleet, long_run.odometer
    statics = [v.corners() for v in long_run.scenario.vehicles]
    solid = Footprints(town)  # building footprints
    for quads, state in long_run.frames:
        assert any_overlap(quads + statics) is None  # no car in a car or a static vehicle
        pts = np.concatenate([np.vstack([q, q.mean(axis=0)]) for q in quads])
        assert not solid.inside(pts).any()
        driving = np.repeat(state == DRIVING, 5)  # parked cars stand on shoulders
        on = town.on_surface(pts, "driving") | town.on_surface(pts, "shoulder")
        assert on[driving].all()
    moving = f.state == DRIVING
    assert np.median(odometer[moving]) > 150.0  # the traffic flows


def test_parked_cars_pull_out_and_others_park(long_run):
    f, frames = long_run.fleet, long_run.frames
    n_spots = len(f.spots)
    first, last = frames[0][1], np.array([st for _, st in frames])
    left = (last[:, :n_spots] == DRIVING).any(axis=0)
    parked_later = (last[:, n_spots:] == PARKED).any(axis=0)
    assert (first[:n_spots] == PARKED).all()
    assert left.sum() >= 2
    assert parked_later.sum() >= 1


def test_a_parked_cars_spot_is_where_it_stands(town, lanes):
    """A spot's arc length and offset on its lane put a car where the town's car stands
    (also next to a bend in the lane's polyline), so pulling out starts from there."""
    f = Fleet(lanes, stream(0, "traffic"), 0, parked=town.parked, turnover=1.0)
    spots = [sp for sp in f.spots if sp.lane >= 0]
    assert len(spots) >= 10
    for sp in spots:
        x, y, _ = lanes.paths.pose(np.array([sp.lane]), np.array([sp.s]), np.array([sp.d]))
        assert np.hypot(x[0] - sp.vehicle.x, y[0] - sp.vehicle.y) < 0.3


@pytest.mark.parametrize("came_from_behind", [False, True])
def test_the_ugv_is_a_leader(lanes, came_from_behind):
    """A car behind the UGV stopped in a lane without neighbours queues behind it; also
    when the UGV stood behind the car at earlier decisions (the lanes it blocks follow
    it)."""
    single = ~lanes.junction & lanes.live() & (lanes.left < 0) & (lanes.right < 0)
    lane = int(np.argmax(lanes.length * single))
    s_ugv = lanes.length[lane] - 8.0

    def box_at(s):
        x, y, h = (float(a[0]) for a in lanes.paths.pose(np.array([lane]), np.array([s])))
        return Box(x, y, h, 3.9, 1.8)

    ugv = box_at(s_ugv)
    x, y, h = ugv.x, ugv.y, ugv.yaw
    f = Fleet(lanes, stream(1, "traffic"), 1, avoid=Box(0.0, 1e6, 0.0, 1.0, 1.0))
    f.lane[0], f.s[0], f.v[0] = lane, 5.0, 10.0
    f.route[0] = [lane]
    f._extend(0)
    if came_from_behind:
        f.v[0] = 0.0
        for _ in range(3):
            f.update(1.0, box_at(1.0))
    quad = box_corners(x, y, h, 3.9, 1.8)
    for _ in range(60):
        f.update(1.0, ugv)
        assert not boxes_overlap(fleet_corners(f)[0], quad)
    assert f.v[0] < 0.1 and f.lane[0] == lane
    gap = s_ugv - 1.95 - (f.s[0] + f.half[0])
    assert 1.0 < gap < 6.0  # queued behind it, at about its standstill distance


def test_a_short_link_between_junctions_is_no_way_in(lanes):
    """A car leaving a junction onto a link shorter than one decision's travel stops on it
    while a lane conflicting with the next junction lane is held: its grant ended at
    the link (it used to cross the link within one decision and enter unasked)."""
    junction = lanes.junction
    found = [
        (j1, link, j2, j3)
        for j1 in np.nonzero(junction & lanes.live())[0].tolist()
        for link in lanes.successors[j1]
        if not junction[link] and lanes.length[link] < 12.0
        for j2 in lanes.successors[link]
        if junction[j2]
        for j3 in np.nonzero(lanes.conflicts[j2])[0].tolist()
        if j3 not in (j1, j2) and j3 not in lanes.successors[link]
    ]
    # the straightest: no curve to slow the car down before the link
    j1, link, j2, j3 = max(found, key=lambda q: min(lanes.curve_speed[[q[0], q[2]]]))
    f = Fleet(lanes, stream(2, "traffic"), 2, avoid=Box(0.0, 1e6, 0.0, 1.0, 1.0))
    for i, lane, s in ((0, j1, lanes.length[j1] - 6.0), (1, j3, lanes.length[j3] / 2)):
        f.lane[i], f.s[i], f.v[i] = lane, s, 10.0 * (i == 0)
        f.route[i] = [lane]
        f._extend(i)
        f.granted[i], f.held[i] = True, [lane]
        f.held_count[lane] += 1
    f.route[0] = [j1, link, j2, *lanes.successors[j2][:1]]
    f.next1[0], f.next2[0] = link, j2
    f.frozen[1] = True  # stands in the junction, holding its lane
    for _ in range(10):
        f.update(2.0)  # decisions at 0.5 Hz: 20 m of travel, more than the link
        assert f.lane[0] != j2
    assert f.lane[0] == link and f.v[0] < 0.1


def test_same_seed_same_traffic_other_seed_other(town, lanes, scenario, ugv_start):
    def run(seed):
        f = make_fleet(town, lanes, scenario, ugv_start, seed=seed, n=20)
        for _ in range(30):
            f.update(1.0, ugv_start)
        return np.column_stack([f.x, f.y, f.yaw])

    a, b, c = run(5), run(5), run(6)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
