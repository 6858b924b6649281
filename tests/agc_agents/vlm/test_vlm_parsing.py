"""Reply parsing: what models really send, directly and through litellm's mock_response."""

import pytest

from agc_agents.vlm import LiteLLMClient, parse_reply, prompts
from agc_agents.vlm.parsing import extract_json_values
from agc_agents.vlm.types import BadSchema, EmptyReply, NoJSON, OutOfImage, WrongCount

SIZE = (1280, 960)
WP10 = "[" + ", ".join(f"[{100 + 50 * i}, {200 + 20 * i}]" for i in range(10)) + "]"

GOOD = [
    (
        "locate",
        '```json\n{"point": [640, 480], "height": -1}\n```',
        {"point": [640, 480], "height": -1},
    ),
    (
        "locate",
        'Sure! The truck is here: {"point": [10, 20], "height": 0}. Hope it helps.',
        {"point": [10, 20], "height": 0},
    ),
    ("locate", '{"point": [640, 480], "height": 1,}', {"point": [640, 480], "height": 1}),
    (
        "locate",
        '{"point": ["640", "480.5"], "height": "-1"}',
        {"point": [640, 480.5], "height": -1},
    ),
    ("locate", "{'point': (640, 480), 'height': 'descend'}", None),
    ("locate", '{"point": "(700, 300)", "height": "hold"}', {"point": [700, 300], "height": 0}),
    ("locate", '{"point": {"x": 5, "y": 6}, "height": +1}', {"point": [5, 6], "height": 1}),
    (
        "locate_planar",
        'First guess {"point": [1, 2]} but on reflection {"point": [300, 400]}',
        {"point": [300, 400]},
    ),
    ("locate_planar", '{"point": [1285, 961]}', {"point": [1280, 960]}),  # within tolerance
    ("plan_path", '{"waypoints": ' + WP10 + "}", None),
    ("plan_path", WP10, None),
    ("drive_fpv", '{"action": "Forward-Left"}', {"action": "forward_left"}),
    ("drive_fpv", '{"action": "brake"}', {"action": "stop"}),
]


@pytest.mark.parametrize("task,raw,expected", GOOD)
def test_lenient_parsing(task, raw, expected):
    out = parse_reply(task, raw, SIZE, n_waypoints=10)
    if expected is not None:
        assert out == expected
    if task == "plan_path":
        assert len(out["waypoints"]) == 10
        assert out["waypoints"][3] == [250.0, 260.0]
    if raw.startswith("{'point'"):
        assert out == {"point": [640, 480], "height": -1}


BAD = [
    ("locate", "", EmptyReply),
    ("locate", "   \n ", EmptyReply),
    ("locate", "I cannot see any truck in this image.", NoJSON),
    ("locate", "{point: [1, 2], height: ???}", NoJSON),
    ("locate", '{"pointy": [1, 2]}', BadSchema),
    ("locate", '{"point": [1, 2]}', BadSchema),  # height missing
    ("locate", '{"point": [1, 2], "height": 5}', BadSchema),
    ("locate", '{"point": [1, 2, 3], "height": 0}', BadSchema),
    ("locate", '{"point": ["left", "top"], "height": 0}', BadSchema),
    ("locate_planar", '{"point": [2000, 100]}', OutOfImage),
    ("locate_planar", '{"point": [-80, 100]}', OutOfImage),
    ("plan_path", '{"waypoints": [[1, 2]]}', WrongCount),
    ("plan_path", '{"waypoints": []}', WrongCount),
    ("plan_path", '{"waypoints": [[1, 2], [3000, 4]]}', OutOfImage),
    ("plan_path", '{"waypoints": "go north"}', BadSchema),
    ("drive_fpv", '{"action": "fly"}', BadSchema),
]


@pytest.mark.parametrize("task,raw,err", BAD)
def test_failures_are_typed_and_keep_raw(task, raw, err):
    with pytest.raises(err) as info:
        parse_reply(task, raw, SIZE)
    assert info.value.raw == raw
    assert type(info.value) is err


def test_strict_count():
    wp9 = '{"waypoints": [' + ", ".join(f"[{i}, {i}]" for i in range(9)) + "]}"
    assert len(parse_reply("plan_path", wp9, SIZE, n_waypoints=10)["waypoints"]) == 9
    with pytest.raises(WrongCount, match="asked for 10"):
        parse_reply("plan_path", wp9, SIZE, n_waypoints=10, strict_count=True)


def test_best_error_is_reported_among_several_objects():
    # A bare example object first, then the real answer out of the image.
    with pytest.raises(OutOfImage):
        parse_reply("locate_planar", '{"note": "x"} {"point": [5000, 1]}', SIZE)


def test_extract_ignores_braces_in_strings():
    vals = extract_json_values('note {"a": "}{", "b": 1} tail')
    assert vals == [{"a": "}{", "b": 1}]


def test_unknown_task_is_a_programming_error():
    with pytest.raises(ValueError):
        parse_reply("fly", "{}")


MOCKED = [
    ('```json\n{"point": [320, 240], "height": 0}\n```', None),
    ('The answer is {"point": [320, 240], "height": 0} as requested.', None),
    ('{"point": [1, 1], "height": 0}\n{"point": [320, 240], "height": 0}', None),
    ('{"point": [320, 240], "height": 0,}', None),
    ('{"point": ["320", "240"], "height": "0"}', None),
    ('{"point": [9999, 240], "height": 0}', "out_of_image"),
    ("no idea", "no_json"),
    ('{"where": "left"}', "bad_schema"),
]


@pytest.mark.parametrize("text,kind", MOCKED)
def test_through_litellm_mock_response(text, kind):
    import numpy as np

    img = np.zeros((480, 640, 3), np.uint8)
    client = LiteLLMClient("openai/gpt-4o-mini", mock_response=text, retries=0)
    reply = client.query("locate", prompts.locate("the red truck", (640, 480)), [img])
    assert reply.raw == text
    if kind is None:
        assert reply.ok, reply.error
        assert reply.parsed == {"point": [320.0, 240.0], "height": 0}
    else:
        assert not reply.ok and reply.error.kind == kind
        assert reply.error.raw == text
    assert reply.prompt_tokens > 0 and reply.completion_tokens > 0


def test_mock_wrong_count_and_empty_through_litellm():
    import numpy as np

    img = np.zeros((480, 640, 3), np.uint8)
    p = prompts.plan_path((640, 480), "car_goal", (10, 10), (600, 400))
    one = LiteLLMClient("openai/gpt-4o-mini", mock_response='{"waypoints": [[10, 10]]}')
    r = one.query("plan_path", p, [img])
    assert r.error is not None and r.error.kind == "wrong_count"
    # litellm ignores a falsy mock_response, so "empty" is whitespace here.
    empty = LiteLLMClient("openai/gpt-4o-mini", mock_response=" \n")
    r = empty.query("plan_path", p, [img])
    assert r.error is not None and r.error.kind == "empty" and r.raw == " \n"
