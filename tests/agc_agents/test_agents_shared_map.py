import json

import numpy as np
import pytest

from agc_agents.geometry import ground_to_pixel
from agc_agents.shared_map import (
    CAR_COLOR,
    GOAL_COLOR,
    LINE_COLOR,
    UAV_COLOR,
    MapBoard,
    MapPublisher,
    annotate,
    clamp_to_image,
    marker_margin,
)

GREY = np.full((960, 1280, 3), 90, np.uint8)
CAR, GOAL = (300.0, 700.0), (1000.0, 200.0)


def colour_count(img, colour):
    return int(np.all(img == np.array(colour, np.uint8), axis=-1).sum())


def test_full_level_draws_every_mark_in_its_exact_colour():
    img = annotate(GREY, "full", CAR, GOAL, uav_to_goal_m=42.0, car_to_goal_m=57.0)
    assert tuple(img[700, 300]) == CAR_COLOR  # the filled dot
    assert tuple(img[700, 300 + 18]) == CAR_COLOR  # on the ring
    assert tuple(img[200, 1000 - 22]) == GOAL_COLOR
    assert tuple(img[200, 1000 + 8]) == (90, 90, 90)  # the GOAL ring is hollow
    assert tuple(img[480, 640 + 10]) == UAV_COLOR and tuple(img[480 - 10, 640]) == UAV_COLOR
    mid = ((CAR[0] + GOAL[0]) / 2, (CAR[1] + GOAL[1]) / 2)
    assert tuple(img[int(mid[1]), int(mid[0])]) == LINE_COLOR
    top_left = img[:80, :300]
    assert colour_count(top_left, (255, 255, 255)) > 50  # white labels
    assert int((top_left < 30).all(axis=-1).sum()) > 50  # their black outline
    assert GREY[0, 0, 0] == 90  # the input is not drawn on


@pytest.mark.parametrize(
    "level, car, goal, line, cross",
    [
        ("none", False, False, False, False),
        ("goal", False, True, False, False),
        ("car_goal", True, True, False, False),
        ("car_goal_line", True, True, True, False),
        ("full", True, True, True, True),
    ],
)
def test_levels_add_marks_in_order(level, car, goal, line, cross):
    img = annotate(GREY, level, CAR, GOAL, 1.0, 2.0)
    assert (colour_count(img, CAR_COLOR) > 0) == car
    assert (colour_count(img, GOAL_COLOR) > 0) == goal
    assert (colour_count(img, LINE_COLOR) > 0) == line
    assert (colour_count(img, UAV_COLOR) > 0) == cross
    if level == "none":
        np.testing.assert_array_equal(img, GREY)


def test_marks_scale_with_width():
    small = np.full((480, 640, 3), 90, np.uint8)
    img = annotate(small, "car_goal", (150, 350), (500, 100))
    assert tuple(img[350, 150 + 9]) == CAR_COLOR  # radius 18 * 640 / 1280
    assert tuple(img[100, 500 - 11]) == GOAL_COLOR


def test_bad_level():
    with pytest.raises(ValueError, match="annotation level"):
        annotate(GREY, "everything", CAR, GOAL)


def test_clamp_to_image():
    assert clamp_to_image((100, 200), (1280, 960), 30) == ((100.0, 200.0), True)
    assert clamp_to_image((-50, 2000), (1280, 960), 30) == ((30.0, 929.0), False)


def test_publisher_marks_projections_and_flags_off_image_markers():
    board = MapBoard()
    pub = MapPublisher(board, "full", "episode", "original")
    pose = (0.0, 0.0, 60.0, 0.0)
    car, goal = (10.0, 5.0), (400.0, 0.0)  # the goal far beyond the footprint
    shared = pub.publish(GREY, pose, 108.0, 3.0, 3.5, car, goal, None)
    assert board.latest is shared and board.newer_than(3.4) is shared
    assert board.newer_than(3.5) is None
    np.testing.assert_allclose(shared.car_px, ground_to_pixel([car], pose, (1280, 960), 108.0)[0])
    assert shared.car_in_image and not shared.goal_in_image
    m = marker_margin(1280)
    assert shared.goal_px == (640.0, m)  # clamped to the inset top border, straight ahead
    assert tuple(shared.image[int(m), 640 - 22]) == GOAL_COLOR
    record = board.records[-1]
    json.dumps(record)
    assert record["time"] == 3.5 and record["goal_px"] == [640.0, m]


def test_perceived_goal_waits_for_a_localisation():
    board = MapBoard(keep_images=True)
    pub = MapPublisher(board, "goal", "perceived")
    pose = (0.0, 0.0, 60.0, 0.0)
    assert pub.publish(GREY, pose, 108.0, 0.0, 0.0, (1, 1), (20, 20), None) is None
    assert pub.skipped == 1 and board.latest is None
    shared = pub.publish(GREY, pose, 108.0, 1.0, 1.0, (1, 1), (20, 20), (-5.0, 3.0))
    assert shared.goal_xy == (-5.0, 3.0) and board.history == [shared]
