"""Turn a model's text into the task's JSON, surviving what models really send.

Handled: code fences, prose around the JSON, several JSON objects (the last one that
validates wins: models tend to restate a corrected answer at the end), trailing commas,
single quotes, unquoted keys, Python literals, numbers as strings, points written as
``"u, v"`` / ``{"x":..,"y":..}``, height words (``"descend"``), action spellings
(``"Forward-Left"``). Failures raise a distinct :class:`VLMError` subclass that keeps the
raw text: :class:`EmptyReply`, :class:`NoJSON`, :class:`BadSchema`, :class:`OutOfImage`,
:class:`WrongCount`.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from typing import Any

from agc_agents.vlm.types import (
    DRIVE_ACTIONS,
    TASKS,
    BadSchema,
    EmptyReply,
    NoJSON,
    OutOfImage,
    TooLarge,
    VLMError,
    WrongCount,
)

DEFAULT_TOLERANCE = 0.02
"""Points up to this fraction of the image size outside it are clipped to the border;
farther out they are :class:`OutOfImage`."""

_HEIGHT_WORDS = {
    "descend": -1,
    "down": -1,
    "lower": -1,
    "decrease": -1,
    "-": -1,
    "hold": 0,
    "stay": 0,
    "keep": 0,
    "maintain": 0,
    "none": 0,
    "level": 0,
    "ascend": 1,
    "up": 1,
    "climb": 1,
    "rise": 1,
    "higher": 1,
    "increase": 1,
    "+": 1,
}
_ACTION_SYNONYMS = {
    "forward": "forward",
    "ahead": "forward",
    "straight": "forward",
    "go": "forward",
    "forward_left": "forward_left",
    "left": "forward_left",
    "turn_left": "forward_left",
    "forward_right": "forward_right",
    "right": "forward_right",
    "turn_right": "forward_right",
    "reverse": "reverse",
    "back": "reverse",
    "backward": "reverse",
    "backwards": "reverse",
    "reverse_left": "reverse_left",
    "back_left": "reverse_left",
    "backward_left": "reverse_left",
    "reverse_right": "reverse_right",
    "back_right": "reverse_right",
    "backward_right": "reverse_right",
    "stop": "stop",
    "brake": "stop",
    "halt": "stop",
    "wait": "stop",
}
_NUMBER_RE = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


MAX_REPLY_CHARS = 100_000
"""Longest reply parsed: a longer one is :class:`TooLarge` (this project's answers are a
few hundred characters; prose around them a few thousand)."""

MAX_DEPTH = 16
"""Deepest bracket nesting decoded as one JSON value (the tasks' answers nest 3 deep);
deeper groups are searched for shallower values inside them instead."""

MAX_DECODE_CHARS = 8 * MAX_REPLY_CHARS
"""Budget of characters handed to the JSON decoder per reply: with the reply cap, parsing
takes bounded, linear time whatever the text."""

MAX_DECODES = 200
"""Most bracket groups decoded per reply, the last ones first."""

_PAIRS = {"}": "{", "]": "["}
_SPECIAL_RE = re.compile(r"[{}\[\]\"'\\\n]")


@dataclass
class _Group:
    start: int
    end: int
    opener: str
    depth: int = 1  # nesting depth inside, this group's brackets included
    children: list[int] = field(default_factory=list)


def _bracket_groups(text: str) -> tuple[list[_Group], list[int]]:
    """Every balanced ``{...}`` / ``[...]`` group of ``text`` and the indices of the
    outermost ones, in one pass (quotes inside groups are honoured; a string ends at a
    newline; a closer without its opener is skipped; an unclosed opener is dropped and its
    closed children belong to the group around it, or are outermost)."""
    groups: list[_Group] = []
    group_frame: list[int] = []
    # one frame per opener: the frame it was opened in, the group it closed as (-1: never)
    f_parent: list[int] = []
    f_group: list[int] = []
    f_start: list[int] = []
    stack: list[int] = []  # open frames
    s_depth: list[int] = []  # nesting depth inside each open frame so far
    open_count = {"{": 0, "[": 0}
    openers: list[str] = []
    quote = ""
    skip = -1  # the position an escaping backslash consumes
    for m in _SPECIAL_RE.finditer(text):
        k, c = m.start(), m.group()
        if quote:
            if c == "\n":  # JSON strings hold no raw newline, escaped or not
                quote = ""
            elif k == skip:
                continue
            elif c == "\\":
                skip = k + 1
            elif c == quote:
                quote = ""
            continue
        if c == "{" or c == "[":
            f_parent.append(stack[-1] if stack else -1)
            f_group.append(-1)
            f_start.append(k)
            openers.append(c)
            stack.append(len(f_group) - 1)
            s_depth.append(0)
            open_count[c] += 1
        elif c == "}" or c == "]":
            want = _PAIRS[c]
            if not open_count[want]:
                continue
            while True:
                f, depth = stack.pop(), s_depth.pop()
                open_count[openers[f]] -= 1
                if openers[f] == want:
                    break
                s_depth[-1] = max(s_depth[-1], depth + 1)  # an unclosed opener inside
            f_group[f] = len(groups)
            groups.append(_Group(f_start[f], k, want, depth + 1))
            group_frame.append(f)
            if s_depth:
                s_depth[-1] = max(s_depth[-1], depth + 1)
        elif stack and c != "\n" and c != "\\":
            quote = c
    # Each group's parent: the nearest enclosing opener that closed (path-compressed walk).
    roots: list[int] = []
    for idx, f in enumerate(group_frame):
        p = f_parent[f]
        path = []
        while p >= 0 and f_group[p] < 0:
            path.append(p)
            p = f_parent[p]
        for q in path:
            f_parent[q] = p
        if p < 0:
            roots.append(idx)
        else:
            groups[f_group[p]].children.append(idx)
    roots.sort(key=lambda i: groups[i].start)
    return groups, roots


def extract_json_values(text: str, arrays: bool = False) -> list[Any]:
    """The outermost JSON objects found in ``text``, in order, after light repairs (a
    group that does not decode is searched for objects inside it); with ``arrays``, the
    outermost arrays when there is no object (a bare waypoint list). Linear in the text:
    at most :data:`MAX_REPLY_CHARS` are read and the last :data:`MAX_DECODES` candidate
    groups decoded. Never raises."""
    text = text[:MAX_REPLY_CHARS]
    groups, roots = _bracket_groups(text)
    objs = [v for v in _decode(text, groups, roots, "{") if isinstance(v, dict)]
    if objs or not arrays:
        return objs
    return [v for v in _decode(text, groups, roots, "[") if isinstance(v, list)]


def _decode(text: str, groups: list[_Group], roots: list[int], opener: str) -> list[Any]:
    # From the end backwards (the last answer matters most), depth first, within budgets.
    out: list[Any] = []
    chars, tries = MAX_DECODE_CHARS, MAX_DECODES
    todo = list(roots)
    while todo and tries > 0:
        g = groups[todo.pop()]
        if g.opener == opener and g.depth <= MAX_DEPTH and g.end - g.start < chars:
            chars -= g.end - g.start + 1
            tries -= 1
            value = _loads_lenient(text[g.start : g.end + 1])
            if value is not None:
                out.append(value)
                continue
        todo.extend(g.children)
    out.reverse()
    return out


def _loads_lenient(s: str) -> Any:
    try:
        return json.loads(s)
    except (ValueError, RecursionError):
        pass
    t = re.sub(r",\s*([}\]])", r"\1", s)  # trailing commas
    t = re.sub(r"([{,]\s*)([A-Za-z_][A-Za-z0-9_]*)\s*:", r'\1"\2":', t)  # unquoted keys
    # Single quotes: all of them when there are no double quotes, else simple words only.
    t = t.replace("'", '"') if '"' not in s else re.sub(r"'([A-Za-z0-9_ -]*)'", r'"\1"', t)
    t = re.sub(r"\bTrue\b", "true", t)
    t = re.sub(r"\bFalse\b", "false", t)
    t = re.sub(r"\bNone\b", "null", t)
    t = re.sub(r"(?<=[\[,:\s])\+(\d)", r"\1", t)  # "+1"
    t = re.sub(r"\(\s*(-?[\d.]+)\s*,\s*(-?[\d.]+)\s*\)", r"[\1, \2]", t)  # (u, v)
    try:
        return json.loads(t)
    except (ValueError, RecursionError):
        return None


def _find_key(obj: Any, keys: tuple[str, ...], depth: int = 2) -> Any:
    if isinstance(obj, dict):
        lower = {str(k).lower(): v for k, v in obj.items()}
        for k in keys:
            if k in lower:
                return lower[k]
        if depth > 0:
            for v in obj.values():
                found = _find_key(v, keys, depth - 1)
                if found is not None:
                    return found
    return None


def _number(x: Any, what: str, raw: str) -> float:
    if isinstance(x, bool):
        raise BadSchema(f"{what} is a boolean, not a number", raw)
    if isinstance(x, int) and abs(x) > 1 << 64:
        raise BadSchema(f"{what} is out of range: {_short(x)}", raw)
    if isinstance(x, (int, float)):
        val = float(x)
    elif isinstance(x, str) and _NUMBER_RE.fullmatch(x.strip()):
        val = float(x.strip())
    else:
        raise BadSchema(f"{what} is not a number: {_short(x)}", raw)
    if not math.isfinite(val):
        raise BadSchema(f"{what} is not finite: {_short(x)}", raw)
    return val


def _short(x: Any, n: int = 80) -> str:
    text = repr(x)
    return text if len(text) <= n else text[: n - 3] + "..."


def _point(x: Any, what: str, raw: str) -> list[float]:
    if isinstance(x, dict):
        lower = {str(k).lower(): v for k, v in x.items()}
        for ku, kv in (("u", "v"), ("x", "y")):
            if ku in lower and kv in lower:
                return [_number(lower[ku], what, raw), _number(lower[kv], what, raw)]
        raise BadSchema(f"{what} is an object without u/v or x/y: {_short(x)}", raw)
    if isinstance(x, str):
        nums = _NUMBER_RE.findall(x)
        if len(nums) != 2:
            raise BadSchema(f"{what} is a string without exactly two numbers: {_short(x)}", raw)
        return [_number(nums[0], what, raw), _number(nums[1], what, raw)]
    if isinstance(x, (list, tuple)):
        if len(x) != 2:
            raise BadSchema(f"{what} must have 2 coordinates, got {len(x)}", raw)
        return [_number(x[0], what, raw), _number(x[1], what, raw)]
    raise BadSchema(f"{what} is not a point: {_short(x)}", raw)


def _in_image(p: list[float], image_size, tolerance: float, what: str, raw: str) -> list[float]:
    if image_size is None:
        return p
    w, h = float(image_size[0]), float(image_size[1])
    mu, mv = tolerance * w, tolerance * h
    u, v = p
    if u < -mu or u > w + mu or v < -mv or v > h + mv:
        raise OutOfImage(f"{what} ({u:g}, {v:g}) lies outside the {w:g} x {h:g} image", raw)
    return [min(max(u, 0.0), w), min(max(v, 0.0), h)]


def _height(x: Any, raw: str) -> int:
    if isinstance(x, str):
        word = x.strip().lower()
        if word in _HEIGHT_WORDS:
            return _HEIGHT_WORDS[word]
    val = _number(x, "height", raw)
    if val != round(val) or not -1 <= val <= 1:
        raise BadSchema(f"height must be -1, 0 or 1, got {_short(x)}", raw)
    return int(round(val))


def _action(x: Any, raw: str) -> str:
    if not isinstance(x, str):
        raise BadSchema(f"action must be a string, got {_short(x)}", raw)
    key = re.sub(r"[\s-]+", "_", x.strip().lower())
    if key in _ACTION_SYNONYMS:
        return _ACTION_SYNONYMS[key]
    raise BadSchema(f"action {_short(x)} is not one of {DRIVE_ACTIONS}", raw)


def validate(
    task: str,
    obj: Any,
    raw: str = "",
    image_size: tuple[int, int] | None = None,
    n_waypoints: int | None = None,
    strict_count: bool = False,
    tolerance: float = DEFAULT_TOLERANCE,
) -> dict[str, Any]:
    """Check one decoded JSON value against ``task``'s schema; return the normalised dict."""
    if task == "plan_path" and isinstance(obj, list):
        obj = {"waypoints": obj}
    if not isinstance(obj, dict):
        raise BadSchema(f"expected a JSON object, got {type(obj).__name__}", raw)
    if task in ("locate", "locate_planar"):
        pt = _find_key(
            obj,
            (
                "point",
                "pixel",
                "target",
                "location",
                "position",
                "center",
                "centre",
                "coordinates",
                "uv",
            ),
        )
        if pt is None and ("u" in obj and "v" in obj or "x" in obj and "y" in obj):
            pt = obj
        if pt is None:
            raise BadSchema('no "point" in the reply', raw)
        out: dict[str, Any] = {
            "point": _in_image(_point(pt, "point", raw), image_size, tolerance, "point", raw)
        }
        if task == "locate":
            hv = _find_key(obj, ("height", "altitude", "height_command", "z"))
            if hv is None:
                raise BadSchema('no "height" in the reply', raw)
            out["height"] = _height(hv, raw)
        return out
    if task == "plan_path":
        wps = _find_key(obj, ("waypoints", "path", "points", "route"))
        if wps is None:
            raise BadSchema('no "waypoints" in the reply', raw)
        if not isinstance(wps, (list, tuple)):
            raise BadSchema(f"waypoints must be a list, got {type(wps).__name__}", raw)
        if len(wps) < 2:
            raise WrongCount(f"a path needs at least 2 waypoints, got {len(wps)}", raw)
        if strict_count and n_waypoints is not None and len(wps) != n_waypoints:
            raise WrongCount(f"asked for {n_waypoints} waypoints, got {len(wps)}", raw)
        pts = [
            _in_image(_point(p, f"waypoint {i}", raw), image_size, tolerance, f"waypoint {i}", raw)
            for i, p in enumerate(wps)
        ]
        return {"waypoints": pts}
    if task == "drive_fpv":
        a = _find_key(obj, ("action", "command", "move", "primitive"))
        if a is None:
            raise BadSchema('no "action" in the reply', raw)
        return {"action": _action(a, raw)}
    raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")


def parse_reply(
    task: str,
    raw: str | None,
    image_size: tuple[int, int] | None = None,
    n_waypoints: int | None = None,
    strict_count: bool = False,
    tolerance: float = DEFAULT_TOLERANCE,
) -> dict[str, Any]:
    """The validated JSON of a reply to ``task``.

    ``image_size`` is ``(W, H)``; points farther than ``tolerance`` x size outside the
    image raise :class:`OutOfImage`, nearer ones are clipped. Paths need >= 2 waypoints;
    with ``strict_count`` exactly ``n_waypoints``. Raises a :class:`VLMError` subclass
    (with ``.raw`` = the text) on failure, nothing else whatever the text (a reply over
    :data:`MAX_REPLY_CHARS` is :class:`TooLarge`); ``ValueError`` for an unknown task.
    Time is linear in the reply's length.
    """
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
    text = raw if isinstance(raw, str) else ""
    if len(text) > MAX_REPLY_CHARS:
        raise TooLarge(
            f"the reply has {len(text)} characters, over the limit of {MAX_REPLY_CHARS}",
            text[:1000],
        )
    if not text.strip():
        raise EmptyReply("the model sent an empty reply", text)
    values = extract_json_values(text, arrays=task == "plan_path")
    if not values:
        if "{" in text:
            raise NoJSON("the reply has braces but no parseable JSON object", text)
        raise NoJSON("the reply contains no JSON object", text)
    last_err: VLMError | None = None
    for value in reversed(values):
        try:
            return validate(task, value, text, image_size, n_waypoints, strict_count, tolerance)
        except VLMError as e:
            # Keep the error of the latest object that had the task's key: most telling.
            if last_err is None or isinstance(last_err, BadSchema) and not isinstance(e, BadSchema):
                last_err = e
        except (TypeError, ValueError, OverflowError, RecursionError) as e:
            # a value shape no rule above foresaw: a schema failure, never a crash
            if last_err is None:
                last_err = BadSchema(f"unusable JSON ({type(e).__name__}: {e})", text)
    assert last_err is not None
    raise last_err
