"""Reply parsing: what models really send, directly and through litellm's mock_response."""

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agc_agents.vlm import LiteLLMClient, parse_reply, prompts
from agc_agents.vlm.parsing import MAX_REPLY_CHARS, extract_json_values
from agc_agents.vlm.types import (
    ERROR_KINDS,
    TASKS,
    BadSchema,
    EmptyReply,
    NoJSON,
    OutOfImage,
    TooLarge,
    VLMError,
    WrongCount,
)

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


# -- adversarial replies: linear time, bounded input, never an exception but VLMError ----
def _fails_cleanly(task, text):
    try:
        return parse_reply(task, text, SIZE, n_waypoints=10)
    except VLMError as e:
        return e


@pytest.mark.parametrize("task", TASKS)
def test_deep_nesting_neither_hangs_nor_recurses(task):
    # quadratic before: '{' * 8000 + '}' * 8000 took 17 s; 300 KB nested raised RecursionError
    assert isinstance(_fails_cleanly(task, "{" * 8000 + "}" * 8000), VLMError)
    assert isinstance(_fails_cleanly(task, "[" * 150_000 + "]" * 150_000), TooLarge)
    for text in ("[" * 90_000, "{[" * 40_000 + "]}" * 9_000, '{"a":' * 15_000 + "1" + "}" * 15_000):
        assert isinstance(_fails_cleanly(task, text), VLMError)


def test_an_answer_after_deep_junk_is_still_found():
    text = "{" * 5000 + " junk " + "}" * 4000 + ' final: {"point": [10, 20], "height": 0}'
    assert parse_reply("locate", text, SIZE) == {"point": [10.0, 20.0], "height": 0}


def test_many_objects_keep_the_last_answer():
    text = '{"x": 1} ' * 10_000 + '{"point": [3, 4]}'
    assert parse_reply("locate_planar", text, SIZE) == {"point": [3.0, 4.0]}


def test_numbers_out_of_float_range_are_schema_errors():
    huge = "1" + "0" * 400
    for raw in (f'{{"point": [{huge}, 2]}}', '{"point": [1e999, 2]}', '{"point": "1e999, 2"}'):
        with pytest.raises(BadSchema):
            parse_reply("locate_planar", raw, None)


def test_an_over_long_reply_is_too_large_with_its_head_kept():
    with pytest.raises(TooLarge) as e:
        parse_reply("locate_planar", '{"point": [1, 2]}' + " " * MAX_REPLY_CHARS, SIZE)
    assert e.value.raw.startswith('{"point"') and len(e.value.raw) <= 1000


def test_unclosed_outer_groups_do_not_hide_closed_inner_answers():
    text = 'Here {reasoning: the truck [maybe {"point": [7, 8]} is it'
    assert parse_reply("locate_planar", text, SIZE) == {"point": [7.0, 8.0]}
    # an unterminated string ends at its line, even after a backslash
    text = '{"note": "it\'s at C:\\\n{"point": [7, 8]}'
    assert parse_reply("locate_planar", text, SIZE) == {"point": [7.0, 8.0]}


JSONISH = st.text(alphabet="{}[]\",:'\\ \n0123456789.-+eEtruefalsnpoihgwyacd_", max_size=400)


@settings(max_examples=300, deadline=None)
@given(task=st.sampled_from(TASKS), text=JSONISH)
def test_any_text_parses_or_fails_with_a_vlm_error(task, text):
    out = _fails_cleanly(task, text)
    assert isinstance(out, (dict, VLMError))
    if isinstance(out, VLMError):
        assert out.kind in ERROR_KINDS and isinstance(out.raw, str)


ANSWER = st.fixed_dictionaries(
    {
        "point": st.tuples(st.integers(0, 1280), st.integers(0, 960)).map(list),
        "height": st.sampled_from([-1, 0, 1]),
    }
)


@settings(max_examples=200, deadline=None)
@given(answer=ANSWER, before=JSONISH, after=st.text(alphabet="abc xyz.!\n", max_size=80))
def test_a_valid_answer_after_any_junk_is_found(answer, before, after):
    # a model's reasoning first (anything, brackets included), then the answer on its line
    text = before + "\n" + json.dumps(answer) + "\n" + after
    assert parse_reply("locate", text, SIZE) == {
        "point": [float(v) for v in answer["point"]],
        "height": answer["height"],
    }
