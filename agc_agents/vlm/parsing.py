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
from typing import Any

from agc_agents.vlm.types import (
    DRIVE_ACTIONS,
    TASKS,
    BadSchema,
    EmptyReply,
    NoJSON,
    OutOfImage,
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


def extract_json_values(text: str, arrays: bool = False) -> list[Any]:
    """Every top-level JSON object found in ``text``, in order, after light repairs
    (unparseable brace groups are skipped); with ``arrays``, top-level arrays when there
    is no object (a bare waypoint list)."""
    objs = [v for v in _decode_groups(text, "{", "}") if isinstance(v, dict)]
    if objs or not arrays:
        return objs
    return [v for v in _decode_groups(text, "[", "]") if isinstance(v, list)]


def _decode_groups(text: str, open_c: str, close_c: str) -> list[Any]:
    out = []
    i, n = 0, len(text)
    while i < n:
        start = text.find(open_c, i)
        if start < 0:
            break
        end = _match(text, start, open_c, close_c)
        if end < 0:
            # Unbalanced: try the rest as is (a truncated reply may still close later).
            break
        value = _loads_lenient(text[start : end + 1])
        if value is not None:
            out.append(value)
            i = end + 1
        else:
            i = start + 1
    return out


def _match(text: str, start: int, open_c: str, close_c: str) -> int:
    depth, in_str, quote, esc = 0, False, "", False
    for k in range(start, len(text)):
        c = text[k]
        if in_str:
            if esc:
                esc = False
            elif c == "\\":
                esc = True
            elif c == quote:
                in_str = False
        elif c in "\"'":
            in_str, quote = True, c
        elif c == open_c:
            depth += 1
        elif c == close_c:
            depth -= 1
            if depth == 0:
                return k
    return -1


def _loads_lenient(s: str) -> Any:
    try:
        return json.loads(s)
    except ValueError:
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
    except ValueError:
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
    if isinstance(x, (int, float)):
        val = float(x)
    elif isinstance(x, str) and _NUMBER_RE.fullmatch(x.strip()):
        val = float(x.strip())
    else:
        raise BadSchema(f"{what} is not a number: {x!r}", raw)
    if not math.isfinite(val):
        raise BadSchema(f"{what} is not finite: {x!r}", raw)
    return val


def _point(x: Any, what: str, raw: str) -> list[float]:
    if isinstance(x, dict):
        lower = {str(k).lower(): v for k, v in x.items()}
        for ku, kv in (("u", "v"), ("x", "y")):
            if ku in lower and kv in lower:
                return [_number(lower[ku], what, raw), _number(lower[kv], what, raw)]
        raise BadSchema(f"{what} is an object without u/v or x/y: {x!r}", raw)
    if isinstance(x, str):
        nums = _NUMBER_RE.findall(x)
        if len(nums) != 2:
            raise BadSchema(f"{what} is a string without exactly two numbers: {x!r}", raw)
        return [float(nums[0]), float(nums[1])]
    if isinstance(x, (list, tuple)):
        if len(x) != 2:
            raise BadSchema(f"{what} must have 2 coordinates, got {len(x)}", raw)
        return [_number(x[0], what, raw), _number(x[1], what, raw)]
    raise BadSchema(f"{what} is not a point: {x!r}", raw)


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
        raise BadSchema(f"height must be -1, 0 or 1, got {x!r}", raw)
    return int(round(val))


def _action(x: Any, raw: str) -> str:
    if not isinstance(x, str):
        raise BadSchema(f"action must be a string, got {x!r}", raw)
    key = re.sub(r"[\s-]+", "_", x.strip().lower())
    if key in _ACTION_SYNONYMS:
        return _ACTION_SYNONYMS[key]
    raise BadSchema(f"action {x!r} is not one of {DRIVE_ACTIONS}", raw)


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
    (with ``.raw`` = the text) on failure; ``ValueError`` for an unknown task.
    """
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
    text = raw or ""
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
    assert last_err is not None
    raise last_err
