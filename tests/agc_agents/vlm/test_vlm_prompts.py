"""Prompt templates and reading them back."""

import pytest

from agc_agents.vlm import prompts


def test_locate_templates():
    p = prompts.locate('Find the "red" truck near the park.', (1280, 960))
    assert p.startswith("TASK: locate\n") and "1280 x 960" in p
    info = prompts.parse_prompt(p)
    assert info.task == "locate" and info.image_size == (1280, 960)
    assert info.instruction == "Find the 'red' truck near the park." and info.colors == ("red",)
    orig = prompts.locate(None, (640, 480))
    assert "Instruction" not in orig and "the target truck" in orig
    assert prompts.parse_prompt(orig).colors == ()
    assert prompts.parse_prompt(prompts.locate_planar("a blue van", (64, 48))).task == (
        "locate_planar"
    )


def test_target_colour_beats_landmark_colours():
    p = prompts.locate("Go past the red house to the white truck", (100, 100))
    assert prompts.parse_prompt(p).colors == ("white",)
    grey = prompts.parse_prompt(prompts.locate("the gray lorry", (100, 100)))
    assert grey.colors == ("grey",)


@pytest.mark.parametrize("level", prompts.LEVELS)
def test_plan_path_legend_and_coordinates(level):
    p = prompts.plan_path((1280, 960), level, (100.4, 200.6), (900, 300), n_waypoints=8)
    info = prompts.parse_prompt(p)
    assert info.task == "plan_path" and info.n_waypoints == 8
    assert info.car_px == (100.0, 201.0) and info.goal_px == (900.0, 300.0)
    assert ("yellow" in p) == (level in ("car_goal_line", "full"))
    assert ("blue ring" in p) == (level in ("car_goal", "car_goal_line", "full"))
    assert ("red ring" in p) == (level != "none")
    bare = prompts.parse_prompt(prompts.plan_path((1280, 960), level))
    assert bare.car_px is None and bare.goal_px is None and bare.n_waypoints == 10
    with pytest.raises(ValueError):
        prompts.plan_path((1280, 960), "everything")


def test_drive_fpv_bearing_words():
    left = prompts.parse_prompt(prompts.drive_fpv(None, (960, 540), 42.0, 35.0))
    assert left.goal_bearing_deg == 35.0 and left.goal_distance_m == 42.0
    right = prompts.parse_prompt(prompts.drive_fpv("x", (960, 540), 5.0, -100.0))
    assert right.goal_bearing_deg == -100.0
    wrapped = prompts.parse_prompt(prompts.drive_fpv(None, (960, 540), 5.0, 350.0))
    assert wrapped.goal_bearing_deg == -10.0  # 350 deg left = 10 deg right
    assert prompts.parse_prompt(prompts.drive_fpv(None, (960, 540), 5.0, 0.0)).goal_bearing_deg == 0


@pytest.mark.parametrize(
    "text,task",
    [
        ("Give me the waypoints of a route from the car to the goal", "plan_path"),
        ('Which action? Answer {"action": ...}', "drive_fpv"),
        ('Locate the truck. Reply {"point": [u, v], "height": h}', "locate"),
        ("Find the truck and give its pixel", "locate_planar"),
        ("Tell me a joke", None),
    ],
)
def test_infer_task_keywords(text, task):
    assert prompts.infer_task(text) == task


def test_foreign_prompt_colours_only_from_vehicle_phrases():
    text = "A red ring marks the goal. Find the orange truck."
    assert prompts.parse_prompt(text).colors == ("orange",)
