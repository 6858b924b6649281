"""The path geometry and action tables of agc_env.gym (no simulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agc_env.gym import (
    UAV_MOVES,
    UGV_PRIMITIVES,
    PathProgress,
    path_feature_size,
    path_features,
    resample_path,
    uav_move,
    ugv_primitive,
)


def test_resample_path_spacing_and_ends():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 7.0]])
    wps = resample_path(line, 5.0)
    steps = np.hypot(*np.diff(np.vstack([line[:1], wps]), axis=0).T)
    assert np.allclose(wps[-1], [10.0, 7.0])
    assert len(wps) == 4  # 17 m in 4 even steps of 4.25 m (along the polyline)
    assert steps.max() <= 5.0 + 1e-9
    assert not np.allclose(wps[0], line[0])  # the start is not a waypoint


def test_resample_path_degenerate():
    assert np.allclose(resample_path([[3.0, 4.0], [3.0, 4.0]], 5.0), [[3.0, 4.0]])
    with pytest.raises(ValueError):
        resample_path(np.zeros((0, 2)))


def test_path_progress_advances_and_projects():
    wps = resample_path([[0.0, 0.0], [20.0, 0.0]], 5.0)
    p = PathProgress(wps, (0.0, 0.0), reach_radius=2.0)
    assert p.update((1.0, 0.5)) == 0 and p.index == 0
    assert p.arc == pytest.approx(1.0) and p.cross_track == pytest.approx(0.5)
    assert p.update((4.0, 0.0)) == 1  # within 2 m of (5, 0)
    assert p.update((10.4, 3.5)) == 1  # passed (10, 0) while 3.5 m <= 4 m off the path
    assert p.index == 2 and not p.done
    assert p.update((10.4, 9.0)) == 0  # far off the path: nothing passes
    p.skip()  # a tracker's timeout: (15, 0) is given up
    assert p.index == 3 and p.update((19.0, 0.0)) == 1 and p.done
    p.skip()
    assert p.index == len(wps)
    assert np.allclose(p.upcoming(3), [[20.0, 0.0]] * 3)


def test_path_progress_window_does_not_shortcut_a_u_turn():
    # Out 30 m east, 6 m north, back 30 m west: the return leg passes 6 m from the start.
    line = [[0.0, 0.0], [30.0, 0.0], [30.0, 6.0], [0.0, 6.0]]
    p = PathProgress(resample_path(line, 5.0), (0.0, 0.0), reach_radius=2.0)
    p.update((2.0, 5.0))  # near the end of the path, but the car has not driven it
    assert p.index == 0 and p.arc < 3.0


def test_path_features_body_frame():
    # Car at the origin facing north (+y); the path goes 10 m north then 10 m west.
    wps = resample_path([[0.0, 0.0], [0.0, 10.0], [-10.0, 10.0]], 5.0)
    p = PathProgress(wps, (0.0, 0.0))
    pose = np.array([0.0, 0.0, 0.0, math.pi / 2, 0.0, 3.0, 0.0, 0.5])
    f = path_features(pose, p, k=3)
    assert f.shape == (path_feature_size(3),) and f.dtype == np.float32
    assert f[0] == pytest.approx(10.0 / 100) and f[1] == pytest.approx(10.0 / 100)  # ahead, left
    assert f[2] == pytest.approx(math.hypot(10, 10) / 100)
    assert f[3] == pytest.approx(3.0 / 12) and f[4] == pytest.approx(0.0, abs=1e-7)
    assert f[5] == pytest.approx(0.25)
    assert f[6] == pytest.approx(0.0, abs=1e-7) and f[7] == pytest.approx(1.0)  # dead ahead
    assert f[8] == pytest.approx(5.0 / 25)
    assert np.allclose(f[9:], np.array([[5, 0], [10, 0], [10, 5]]).ravel() / 25, atol=1e-6)
    far = path_features(np.array([0, 0, 0, 0, 50, 0, 0, 0.0]), PathProgress([[900, 0]], (0, 0)))
    assert far.max() <= 1.0 and far.min() >= -1.0


def test_action_tables():
    assert len(UGV_PRIMITIVES) == 7 and len(UAV_MOVES) == 11
    assert np.allclose(ugv_primitive(UGV_PRIMITIVES.index("forward_right"), 0.5), [0.5, 0.6, 0])
    assert np.allclose(ugv_primitive(UGV_PRIMITIVES.index("reverse"), 0.5), [-0.5, 0, 0])
    assert np.allclose(ugv_primitive(UGV_PRIMITIVES.index("stop")), [0, 0, 1])
    assert np.allclose(uav_move(UAV_MOVES.index("north-west")), [-(0.5**0.5), 0.5**0.5, 0, 0])
    assert np.allclose(uav_move(UAV_MOVES.index("down")), [0, 0, -1, 0])
