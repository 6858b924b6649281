"""The paper's published results, shown beside ours and always labelled as published.

Source: the main results table of the AGC-VLN README (repository ZSN2024/AGC-VLN, file
README.md, "Main results"), 100 closed-loop episodes in CARLA-Air's Town10HD (50
start/goal pairs x 2 runs) with ``gemini-3.7-flash``. Rates are fractions; ``(mean,
std)`` pairs where the paper gives mean +- std; ``None`` where the paper prints "-"
(not applicable or not reported). These are the anchor our table is compared against,
not a target.
"""

from __future__ import annotations

from typing import Any

from agc_agents.bench.metrics import SUMMARY_KEYS

LABEL = "published (paper)"
SUITE = "town10hd"  # the published pairs: the only suite the paper's rows describe
BASIS = "paper: CARLA-Air frames, gemini-3.7-flash"
EPISODES = 100  # 50 Town10HD start/goal pairs x 2 runs
SOURCE = "AGC-VLN paper / README 'Main results' table (ZSN2024/AGC-VLN)"

_COLUMNS = SUMMARY_KEYS[1:]  # every summary column but the episode count


def _row(*values: Any) -> dict[str, Any]:
    return dict(zip(_COLUMNS, values, strict=True))


PUBLISHED: dict[str, dict[str, Any]] = {
    "ugv-fpv": _row(
        0.12, None, 0.12, 0.116, (115.2, 65.6), 0.0, (28.2, 3.0), (12.1, 4.0), None, (49.4, 4.0)
    ),
    "uav-spf": _row(
        None, 0.20, 0.20, 0.18, (155.5, 94.9), 0.0, (58.5, 9.6), (12.9, 6.5), (119.1, 74.1), None
    ),
    "uav-3dspf": _row(
        None, 0.60, 0.60, 0.46, (30.0, 40.9), 0.0, (104.0, 8.0), (13.0, 7.1), (84.3, 36.7), None
    ),
    "agc-vln": _row(
        0.75,
        0.50,
        0.77,
        0.62,
        (10.9, 16.2),
        0.27,
        (82.2, 27.0),
        (12.1, 2.9),
        (65.1, 22.2),
        (43.5, 14.0),
    ),
}
"""Our methods' published rows: ``ugv-fpv`` is the paper's "UGV-only VLM", ``uav-spf``
"UAV-only SPF", ``uav-3dspf`` "UAV-only 3D-SPF", ``agc-vln`` "AGC-VLN (ours)"."""

PAPER_NAMES = {
    "ugv-fpv": "UGV-only VLM",
    "uav-spf": "UAV-only SPF",
    "uav-3dspf": "UAV-only 3D-SPF",
    "agc-vln": "AGC-VLN",
}

PUBLISHED_OTHER: dict[str, dict[str, Any]] = {
    "OpenFly": _row(None, 0.0, 0.0, 0.0, (78.4, 18.7), 0.0, None, (34.1, 7.3), (56.4, 16.0), None),
    "FineCog-Nav": _row(
        None, 0.13, 0.13, 0.10, (28.4, 12.9), 0.0, (177.2, 35.4), (58.0, 12.4), (19.9, 10.4), None
    ),
    "3DG-VLN": _row(
        None, 0.33, 0.33, 0.26, (49.6, 32.1), 0.0, (142.1, 60.4), (11.7, 5.2), (49.2, 21.7), None
    ),
    "Travel UAV": _row(
        None,
        0.53,
        0.53,
        0.45,
        (30.3, 24.3),
        0.0,
        (115.8, 63.4),
        (21.0, 11.5),
        (42.24, 27.70),
        None,
    ),
}
"""Single-agent baselines the paper cites (not implemented here), for reference only."""


def published_row(team: str) -> dict[str, Any] | None:
    """The published row for a method name (``make_team`` name), or None."""
    return PUBLISHED.get(team)


def applies_to(suites) -> bool:
    """Whether the paper's rows describe a run on ``suites`` (only :data:`SUITE`)."""
    return set(suites) == {SUITE}
