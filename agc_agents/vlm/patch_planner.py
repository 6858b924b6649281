"""A route planner with a VLM's limits (``offline.planner=patch``).

The exact planner (:func:`agc_agents.vlm.offline.plan_route`) solves a minimum-cost
search over a pixel-accurate road mask: no VLM does that. A VLM sees the image as a
grid of visual tokens (a patch of ``patch_px`` pixels each: Qwen2.5-VL's 14 px patches
merged 2 x 2 make 28 px tokens; other models differ, hence the setting) and writes the
waypoints as text, one after the other, without a search it can go back on. This
planner has those limits and no others (no random errors are injected):

- it reads the road only as the share of road pixels in each patch (the same road
  perception as the exact planner, averaged into tokens): a lane narrower than a
  patch, or a building corner inside one, is blurred into its neighbours;
- it decodes the route patch by patch from CAR: each step picks one of the 8
  neighbouring patches by a score of the road ahead along that heading (the next
  ``lookahead`` patches, nearer ones weighing more), of progress toward GOAL and of
  the turn it makes, drawn at the request's temperature (greedy at 0) as a model
  draws its next token; it never revisits a patch and never backtracks, so a street
  that looked good and dead-ends is followed into the dead end;
- when it is next to GOAL's patch, or has spent its step budget, or has nowhere new
  to go, it ends the route at GOAL (asked to end there, a model does, whatever lies in
  between);
- the route is reduced to exactly the asked number of waypoints (corners first), each
  at its patch's centre: the precision a token grid gives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from agc_agents.vlm.polyline import simplify
from agc_agents.vlm.sampling import softmax_choice

_DIRS = tuple((dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dx or dy)


@dataclass(frozen=True)
class PatchConfig:
    """The patch planner's settings.

    Attributes:
        patch_px: pixels of the image as sent per visual token (14-32 for today's VLMs).
        lookahead: patches looked ahead along a heading.
        road_weight, goal_weight, turn_weight: the step score's terms: the road share
            ahead (0-1), the cosine of the heading to GOAL (-1-1), the turn (0-1 for
            0-180 deg).
        step_budget: the most steps, as a multiple of the patch distance CAR-GOAL
            (plus 4).
    """

    patch_px: int = 28
    lookahead: int = 3
    road_weight: float = 2.0
    goal_weight: float = 1.0
    turn_weight: float = 0.5
    step_budget: float = 3.0

    def __post_init__(self):
        if not 4 <= int(self.patch_px) <= 128:
            raise ValueError(f"patch_px must be in [4, 128], got {self.patch_px}")
        if self.lookahead < 1:
            raise ValueError(f"lookahead must be >= 1, got {self.lookahead}")


def patch_road(road: np.ndarray, image_size: tuple[int, int], patch_px: int) -> np.ndarray:
    """The share of road in each ``patch_px`` patch of the image (rows, cols), from a
    road mask at any resolution covering the image."""
    w, h = image_size
    gw, gh = math.ceil(w / patch_px), math.ceil(h / patch_px)
    full = cv2.resize(road.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    pad = np.zeros((gh * patch_px, gw * patch_px), np.float32)
    pad[:h, :w] = full
    share = pad.reshape(gh, patch_px, gw, patch_px).sum(axis=(1, 3))
    # Edge patches hold fewer image pixels: share of what they hold.
    rows = np.minimum(patch_px, h - np.arange(gh) * patch_px)[:, None]
    cols = np.minimum(patch_px, w - np.arange(gw) * patch_px)[None, :]
    return share / (rows * cols)


def decode_route(
    grid: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    cfg: PatchConfig,
    temperature: float = 0.0,
    rng: np.random.Generator | None = None,
) -> list[tuple[int, int]]:
    """Patch cells ``(col, row)`` from ``start`` toward ``goal``, one step at a time (see
    the module docstring); ends next to ``goal`` or when out of steps or options."""
    gh, gw = grid.shape
    decay = np.array([0.7**j for j in range(cfg.lookahead)])
    decay /= decay.sum()
    path = [start]
    seen = {start}
    c = start
    heading = np.array([goal[0] - start[0], goal[1] - start[1]], float)
    budget = int(cfg.step_budget * max(abs(goal[0] - start[0]), abs(goal[1] - start[1]))) + 4
    for _ in range(budget):
        if max(abs(goal[0] - c[0]), abs(goal[1] - c[1])) <= 1:
            break
        to_goal = np.array([goal[0] - c[0], goal[1] - c[1]], float)
        to_goal /= max(np.linalg.norm(to_goal), 1e-9)
        options, logits = [], []
        for dx, dy in _DIRS:
            nxt = (c[0] + dx, c[1] + dy)
            if not (0 <= nxt[0] < gw and 0 <= nxt[1] < gh) or nxt in seen:
                continue
            ahead = []
            for j in range(1, cfg.lookahead + 1):
                x, y = c[0] + j * dx, c[1] + j * dy
                ahead.append(grid[y, x] if 0 <= x < gw and 0 <= y < gh else 0.0)
            d = np.array([dx, dy], float) / math.hypot(dx, dy)
            norm = max(np.linalg.norm(heading), 1e-9)
            turn = math.acos(float(np.clip(d @ heading / norm, -1.0, 1.0))) / math.pi
            logits.append(
                cfg.road_weight * float(decay @ np.asarray(ahead))
                + cfg.goal_weight * float(d @ to_goal)
                - cfg.turn_weight * turn
            )
            options.append((nxt, d))
        if not options:
            break
        k = softmax_choice(logits, temperature, rng)
        c, heading = options[k]
        path.append(c)
        seen.add(c)
    return path


def patch_route(
    road: np.ndarray,
    image_size: tuple[int, int],
    car_px: tuple[float, float],
    goal_px: tuple[float, float],
    n: int,
    cfg: PatchConfig,
    temperature: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """``n`` waypoints (pixels of the image, at patch centres) from CAR to GOAL.

    ``road`` is the road mask at any resolution covering the image of ``image_size``
    ``(W, H)``."""
    p = int(cfg.patch_px)
    grid = patch_road(road, image_size, p)
    gh, gw = grid.shape

    def cell(px: tuple[float, float]) -> tuple[int, int]:
        return (
            int(min(max(px[0] // p, 0), gw - 1)),
            int(min(max(px[1] // p, 0), gh - 1)),
        )

    def centre(c: tuple[int, int]) -> tuple[float, float]:
        return ((c[0] + 0.5) * p, (c[1] + 0.5) * p)

    start, goal = cell(car_px), cell(goal_px)
    cells = decode_route(grid, start, goal, cfg, temperature, rng)
    if cells[-1] != goal:
        cells.append(goal)
    pts = np.array([centre(c) for c in cells], float)
    if len(pts) < 2:
        pts = np.vstack([pts, pts])
    out = simplify(pts, n)
    # Patch precision: every waypoint at the centre of the patch it falls in.
    out = (np.floor(out / p) + 0.5) * p
    w, h = image_size
    out[:, 0] = np.clip(out[:, 0], 0, w - 1)
    out[:, 1] = np.clip(out[:, 1], 0, h - 1)
    return out
