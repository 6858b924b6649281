"""Car following (IDM) and lane-change choice (MOBIL)."""

import numpy as np

from agc_env.traffic.idm import DriverParams, idm_accel, idm_scalar, mobil_change

P = DriverParams()


def follow(v, gap, v_lead, v0=12.0, seconds=60.0, dt=0.5):
    """Integrate one follower behind a leader at constant speed; returns the gaps."""
    gaps = []
    for _ in range(int(seconds / dt)):
        a = float(idm_accel(np.array([v]), v0, np.array([gap]), np.array([v - v_lead]), P)[0])
        v_new = max(v + a * dt, 0.0)
        gap += (v_lead - 0.5 * (v + v_new)) * dt
        v = v_new
        gaps.append(gap)
    return v, np.array(gaps)


def test_free_road_reaches_the_desired_speed_without_overshoot():
    v, _ = follow(0.0, np.inf, 0.0)
    assert 11.5 < v <= 12.0


def test_a_car_stops_behind_a_stopped_leader_at_the_jam_distance():
    v, gaps = follow(12.0, 60.0, 0.0)
    assert v < 0.05
    assert gaps.min() > 0.8 * P.min_gap
    assert abs(gaps[-1] - P.min_gap) < 0.6


def test_following_settles_at_the_time_headway():
    v, gaps = follow(5.0, 20.0, 8.0, v0=12.0, seconds=120.0)
    assert abs(v - 8.0) < 0.2
    assert gaps.min() > 0 and abs(gaps[-1] - (P.min_gap + 8.0 * P.time_gap)) < 3.0


def test_scalar_and_array_idm_agree():
    for v, v0, gap, dv in (
        (0.0, 10.0, np.inf, 0.0),
        (8.0, 12.0, 15.0, 2.0),
        (3.0, 11.0, 4.0, -1.0),
    ):
        a = float(idm_accel(np.array([v]), v0, np.array([gap]), np.array([dv]), P)[0])
        assert abs(a - idm_scalar(v, v0, gap, dv, P)) < 1e-12


def test_mobil_needs_a_gain_and_a_safe_new_follower():
    assert mobil_change(-1.0, 1.0, 0.0, -0.5, P)  # big gain, follower brakes gently
    assert not mobil_change(-1.0, 1.0, 0.0, -P.safe_decel - 0.5, P)  # unsafe
    assert not mobil_change(0.5, 0.6, 0.0, 0.0, P)  # too little gain
