"""Prompt templates, one per task, and the reader that takes them apart again.

Every template starts with a marker line ``TASK: <task>`` so a server can tell the task
from the text alone; :func:`infer_task` falls back to keywords for other clients' prompts.
Pixel coordinates are ``(u, v)``: ``u`` to the right, ``v`` down, origin at the top-left
corner, in pixels of the image as sent. :func:`parse_prompt` reads back what a template
states (instruction, image size, marker pixels, waypoint count, goal bearing); the
offline responder uses it, exactly as a remote model would read the text.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from agc_agents.vlm.types import DRIVE_ACTIONS, TASKS

LEVELS = ("none", "goal", "car_goal", "car_goal_line", "full")
"""Shared-map annotation levels (what is drawn on the plan_path image)."""

COLOR_WORDS = (
    "red",
    "blue",
    "green",
    "yellow",
    "white",
    "orange",
    "black",
    "silver",
    "grey",
    "gray",
    "brown",
    "purple",
    "pink",
    "beige",
    "cyan",
    "teal",
    "navy",
    "maroon",
    "gold",
)
"""Colour words the instruction reader recognises (see :func:`instruction_colors`)."""

_SYNONYMS = {"gray": "grey", "navy": "blue", "maroon": "red", "gold": "yellow", "teal": "cyan"}

_TARGET_NOUNS = r"(?:truck|lorry|van|vehicle|pickup|car|box truck|delivery truck)"


def _size(image_size: tuple[int, int]) -> tuple[int, int]:
    w, h = int(image_size[0]), int(image_size[1])
    if w <= 0 or h <= 0:
        raise ValueError(f"image_size must be positive (W, H), got {image_size}")
    return w, h


def _image_line(w: int, h: int, what: str) -> str:
    return (
        f"Image: {w} x {h} pixels, {what}. Pixel coordinates are (u, v): u from 0 at the left "
        f"edge to {w - 1} at the right, v from 0 at the top edge to {h - 1} at the bottom."
    )


def _instruction_line(instruction: str | None) -> str:
    if instruction is None:
        return ""
    text = " ".join(str(instruction).split()).replace('"', "'")
    return f'Instruction: "{text}"\n'


def _target_phrase(instruction: str | None, target: str | None) -> str:
    if instruction:
        return "the vehicle the instruction describes"
    return f"the {target}" if target else "the target truck"


def locate(instruction: str | None, image_size: tuple[int, int], target: str | None = None) -> str:
    """The 3D-SPF prompt: the target's pixel and a height command.

    ``instruction=None`` is the original protocol: the instruction is not sent and the
    prompt names the target only by ``target`` (e.g. ``"blue truck"``, as the released
    prompt named its colour), or as "the target truck" when that is None too.
    """
    w, h = _size(image_size)
    target = _target_phrase(instruction, target)
    return (
        "TASK: locate\n"
        "You are the eyes of a drone whose camera looks straight down at a town.\n"
        + _image_line(w, h, "the top of the image is the drone's forward direction")
        + "\n"
        + _instruction_line(instruction)
        + f"Find {target} in the image (trucks have a cab and a longer cargo box).\n"
        "Give the pixel at the centre of its roof, and say how the drone should change its "
        "altitude to see it better: -1 to descend (target found but small or ambiguous), "
        "0 to hold, 1 to ascend (target not visible).\n"
        'Reply with one JSON object and nothing else: {"point": [u, v], "height": -1|0|1}\n'
    )


def locate_planar(
    instruction: str | None, image_size: tuple[int, int], target: str | None = None
) -> str:
    """The SPF prompt: the target's pixel only (fixed altitude); see :func:`locate`."""
    w, h = _size(image_size)
    target = _target_phrase(instruction, target)
    return (
        "TASK: locate_planar\n"
        "You are the eyes of a drone whose camera looks straight down at a town.\n"
        + _image_line(w, h, "the top of the image is the drone's forward direction")
        + "\n"
        + _instruction_line(instruction)
        + f"Find {target} in the image (trucks have a cab and a longer cargo box) and give "
        "the pixel at the centre of its roof. If you cannot see it, give your best guess of "
        "where it most likely is.\n"
        'Reply with one JSON object and nothing else: {"point": [u, v]}\n'
    )


def _legend(level: str) -> str:
    parts = []
    if level in ("car_goal", "car_goal_line", "full"):
        parts.append(
            "a blue ring with a blue dot, labelled CAR, marks the ground vehicle's position"
        )
    if level in ("goal", "car_goal", "car_goal_line", "full"):
        parts.append("a red ring, labelled GOAL, marks the destination")
    if level in ("car_goal_line", "full"):
        parts.append(
            "a yellow straight line joins CAR and GOAL for reference only: it is not a road"
        )
    if level == "full":
        parts.append(
            "a green cross at the image centre marks the drone; the text at the top left "
            "gives the drone's and the car's distances to the goal"
        )
    if not parts:
        return "Nothing is drawn on the image.\n"
    return "Legend: " + "; ".join(parts) + ".\n"


def plan_path(
    image_size: tuple[int, int],
    level: str,
    car_px: tuple[float, float] | None = None,
    goal_px: tuple[float, float] | None = None,
    instruction: str | None = None,
    n_waypoints: int = 10,
) -> str:
    """The route prompt for the shared bird's-eye map.

    ``level`` names what is drawn (see :data:`LEVELS`); the legend describes exactly
    that. ``car_px`` / ``goal_px`` are stated in the text when given (the original gives
    both at every level); ``None`` leaves them out.
    """
    w, h = _size(image_size)
    if level not in LEVELS:
        raise ValueError(f"level must be one of {LEVELS}, got {level!r}")
    if n_waypoints < 2:
        raise ValueError(f"n_waypoints must be >= 2, got {n_waypoints}")
    coords = ""
    if car_px is not None:
        coords += f"CAR is at pixel ({float(car_px[0]):.0f}, {float(car_px[1]):.0f}).\n"
    if goal_px is not None:
        coords += f"GOAL is at pixel ({float(goal_px[0]):.0f}, {float(goal_px[1]):.0f}).\n"
    return (
        "TASK: plan_path\n"
        "The image is a drone's top-down view of a town, shared with a ground vehicle.\n"
        + _image_line(w, h, "seen from straight above")
        + "\n"
        + _legend(level)
        + coords
        + _instruction_line(instruction)
        + f"Plan a drivable route for the ground vehicle from CAR to GOAL along the visible "
        f"roads: exactly {n_waypoints} waypoints, the first at CAR and the last at GOAL, "
        "following the road and turning at intersections, never crossing buildings, trees, "
        "sidewalks or parked vehicles.\n"
        "Reply with one JSON object and nothing else: "
        '{"waypoints": [[u1, v1], [u2, v2], ...]}\n'
    )


def drive_fpv(
    instruction: str | None,
    image_size: tuple[int, int],
    goal_distance_m: float | None,
    goal_bearing_deg: float | None,
) -> str:
    """The first-person driving prompt (the UGV-only baseline).

    ``goal_bearing_deg`` is the goal's direction relative to the car's heading, in
    degrees, counter-clockwise positive like world yaw: positive = to the LEFT. The
    prompt states it in words ("20 degrees to your left"). ``None`` for both: the goal's
    whereabouts are not given (the driver has the view and the instruction only).
    """
    w, h = _size(image_size)
    if goal_distance_m is None or goal_bearing_deg is None:
        goal = "The goal's direction is not given: find the target from what you see.\n"
    else:
        b = float(goal_bearing_deg)
        b = (b + 180.0) % 360.0 - 180.0
        if abs(b) < 0.5:
            bearing = "straight ahead"
        else:
            side = "left" if b > 0 else "right"
            bearing = f"{abs(b):.0f} degrees to your {side}"
        goal = f"The goal is {float(goal_distance_m):.1f} m away, {bearing}.\n"
    actions = ", ".join(DRIVE_ACTIONS)
    return (
        "TASK: drive_fpv\n"
        "You drive a car in a town; the image is from its hood camera looking forward.\n"
        + _image_line(w, h, "the road ahead of the car")
        + "\n"
        + _instruction_line(instruction)
        + goal
        + f"Choose the driving action for the next few seconds, one of: {actions}. Stay on "
        "the road and avoid buildings, trees and vehicles.\n"
        'Reply with one JSON object and nothing else: {"action": "<action>"}\n'
    )


# -- reading prompts back ------------------------------------------------------------------

_TASK_RE = re.compile(r"^\s*TASK:\s*([a-z_]+)", re.IGNORECASE | re.MULTILINE)
_SIZE_RE = re.compile(r"(\d{2,5})\s*(?:x|\u00d7|by)\s*(\d{2,5})\s*(?:pixels|px)", re.IGNORECASE)
_INSTR_RE = re.compile(r'^\s*Instruction:\s*"(.*)"\s*$', re.IGNORECASE | re.MULTILINE)
_NUM = r"(-?\d+(?:\.\d+)?)"
_PX_RE = {
    name: re.compile(
        rf"\b{name}\b[^()\[\]\n]{{0,40}}?(?:pixel|px|at|:)\s*[(\[]\s*{_NUM}\s*,\s*{_NUM}\s*[)\]]",
        re.IGNORECASE,
    )
    for name in ("CAR", "GOAL")
}
_NWP_RE = re.compile(r"(?:exactly\s+)?(\d{1,3})\s+(?:way)?points", re.IGNORECASE)
_DIST_RE = re.compile(rf"{_NUM}\s*(?:m|metres|meters)\b\s*away", re.IGNORECASE)
_BEARING_RE = re.compile(
    rf"{_NUM}\s*(?:degrees|deg|\u00b0)\s*(?:to\s+(?:your|the)\s+)?(left|right)", re.IGNORECASE
)
_BEARING_SIGNED_RE = re.compile(rf"bearing[^0-9\-\n]{{0,20}}{_NUM}", re.IGNORECASE)


@dataclass
class PromptInfo:
    """What a prompt states, as read back by :func:`parse_prompt`.

    ``goal_bearing_deg`` follows :func:`drive_fpv` (positive = left). Fields the text
    does not state are ``None``.
    """

    task: str | None
    instruction: str | None = None
    image_size: tuple[int, int] | None = None
    car_px: tuple[float, float] | None = None
    goal_px: tuple[float, float] | None = None
    n_waypoints: int | None = None
    goal_distance_m: float | None = None
    goal_bearing_deg: float | None = None
    colors: tuple[str, ...] = ()


def infer_task(text: str) -> str | None:
    """The task a prompt asks for: the ``TASK:`` marker, else keywords, else ``None``."""
    m = _TASK_RE.search(text)
    if m and m.group(1).lower() in TASKS:
        return m.group(1).lower()
    t = text.lower()
    if "waypoint" in t or ("path" in t and ("car" in t or "goal" in t)) or "route" in t:
        return "plan_path"
    if '"action"' in t or "driving action" in t or "hood camera" in t or "forward_left" in t:
        return "drive_fpv"
    if '"height"' in t or "altitude" in t or "ascend" in t or "descend" in t:
        return "locate"
    if '"point"' in t or "locate" in t or "find" in t or "truck" in t:
        return "locate_planar"
    return None


def instruction_colors(text: str) -> tuple[str, ...]:
    """Colour words naming the target in ``text``, canonical (``gray`` -> ``grey``),
    in order of appearance, without repeats. "light"/"dark" qualifiers are ignored."""
    found = []
    for m in re.finditer(r"[a-z]+", text.lower()):
        w = m.group(0)
        if w in COLOR_WORDS:
            c = _SYNONYMS.get(w, w)
            if c not in found:
                found.append(c)
    return tuple(found)


def _target_colors(text: str, instruction: str | None) -> tuple[str, ...]:
    if instruction is not None:
        # Colours attached to the target noun first ("the blue truck near the red house").
        m = re.search(rf"((?:[a-z]+[\s,-]+){{0,3}}){_TARGET_NOUNS}\b", instruction.lower())
        if m:
            near = instruction_colors(m.group(1))
            if near:
                return near
        return instruction_colors(instruction)
    # A foreign prompt without an Instruction line: only "<colour> truck" phrases count, so
    # that legend colours ("a red ring") are not taken for the target's.
    cols = []
    for m in re.finditer(rf"\b([a-z]+)[\s-]+{_TARGET_NOUNS}\b", text.lower()):
        for c in instruction_colors(m.group(1)):
            if c not in cols:
                cols.append(c)
    return tuple(cols)


def parse_prompt(text: str) -> PromptInfo:
    """Read back what a prompt states (works best on this module's templates)."""
    info = PromptInfo(task=infer_task(text))
    m = _INSTR_RE.search(text)
    if m:
        info.instruction = m.group(1)
    m = _SIZE_RE.search(text)
    if m:
        info.image_size = (int(m.group(1)), int(m.group(2)))
    for name, rx in _PX_RE.items():
        m = rx.search(text)
        if m:
            setattr(info, f"{name.lower()}_px", (float(m.group(1)), float(m.group(2))))
    m = _NWP_RE.search(text)
    if m and 2 <= int(m.group(1)) <= 200:
        info.n_waypoints = int(m.group(1))
    m = _DIST_RE.search(text)
    if m:
        info.goal_distance_m = float(m.group(1))
    m = _BEARING_RE.search(text)
    if m:
        val = abs(float(m.group(1)))
        info.goal_bearing_deg = val if m.group(2).lower() == "left" else -val
    elif "straight ahead" in text.lower():
        info.goal_bearing_deg = 0.0
    else:
        m = _BEARING_SIGNED_RE.search(text)
        if m:
            info.goal_bearing_deg = float(m.group(1))
    info.colors = _target_colors(text, info.instruction)
    return info
