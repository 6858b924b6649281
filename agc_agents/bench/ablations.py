"""Ablation axes: named sweeps, each an ordered list of levels.

A level is a label and what it changes: env config overrides (dotted keys, as
``--set env.KEY=VALUE`` takes them), team options, or the VLM model. ``agc-vln ablate
AXIS`` runs the axis's methods at each of its levels, one row per method and level
(``agc-vln@traffic=heavy``), with a table and a figure per axis in the report.

Adding an axis is one entry in :data:`AXES` (or a :func:`register` call before the
command line is built)::

    register(Axis("weather", "rain on and off", (Level("off"), Level("rain", {"rain": 1.0}))))
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from agc_agents.bench.batch import DEFAULT_METHODS, Variant
from agc_agents.uav import SEARCHES

Label = str | int | float


@dataclass(frozen=True)
class Level:
    """One level of an axis: its label and the overrides it applies."""

    label: Label
    env: Mapping[str, Any] = field(default_factory=dict)
    team: Mapping[str, Any] = field(default_factory=dict)
    model: str | None = None


@dataclass(frozen=True)
class Axis:
    """A sweep: ``levels`` in the order they are run and plotted (the default sweep).

    ``level_of`` builds a level for a ``--values`` item that is not one of the labels
    (an altitude in metres, a model string); None: only the labels are accepted.
    ``methods`` are the teams run when ``--methods`` is not given.
    """

    name: str
    description: str
    levels: tuple[Level, ...] = ()
    level_of: Callable[[str], Level] | None = None
    methods: tuple[str, ...] = ("agc-vln",)
    values_help: str = ""

    def select(self, values: Sequence[Any] | None = None) -> list[Level]:
        """The levels named by ``values`` (labels, or items for :attr:`level_of`), in
        the given order; all :attr:`levels` without ``values``."""
        if not values:
            if not self.levels:
                raise ValueError(f"the {self.name} sweep needs values ({self.values_help})")
            return list(self.levels)
        by_label = {str(level.label): level for level in self.levels}
        out, bad = [], []
        for v in values:
            if str(v) in by_label:
                out.append(by_label[str(v)])
            elif self.level_of is not None:
                try:
                    out.append(self.level_of(str(v)))
                except ValueError:
                    bad.append(v)
            else:
                bad.append(v)
        if bad:
            accepted = ", ".join(by_label) + (f"; {self.values_help}" if self.values_help else "")
            raise ValueError(f"{self.name} levels are {accepted}; got {bad}")
        return out

    def variants(self, values: Sequence[Any] | None = None) -> list[Variant]:
        """The bench's :class:`~agc_agents.bench.batch.Variant` of each selected level."""
        return [
            Variant(self.name, level.label, dict(level.env), dict(level.team), level.model)
            for level in self.select(values)
        ]


AXES: dict[str, Axis] = {}
"""The registered axes by name, in the order the command line lists them."""


def register(axis: Axis) -> Axis:
    """Add (or replace) an axis of ``agc-vln ablate``."""
    AXES[axis.name] = axis
    return axis


def get_axis(name: str) -> Axis:
    """The registered axis ``name`` (a :class:`ValueError` listing them otherwise)."""
    try:
        return AXES[name]
    except KeyError:
        raise ValueError(f"ablation axis must be one of {tuple(AXES)}, got {name!r}") from None


def ablation_variants(axis: str, values: Sequence[Any] | None = None) -> list[Variant]:
    """The variants of sweep ``axis`` at ``values`` (default: all its levels)."""
    return get_axis(axis).variants(values)


def _number(text: str) -> int | float:
    v = float(text)
    return int(v) if v.is_integer() else v


def _altitude(text: str) -> Level:
    v = _number(text)
    return Level(v, {"uav_altitude": float(v)})


def _traffic(text: str) -> Level:
    """A density name of :data:`agc_env.config.TRAFFIC_DENSITIES`, or a number N: N
    moving cars and N pedestrians."""
    from agc_env.config import TRAFFIC_DENSITIES

    if text in TRAFFIC_DENSITIES:
        return Level(text, {"traffic.density": text, "traffic.cars": None,
                            "traffic.pedestrians": None})  # fmt: skip
    n = int(text)
    if n < 0:
        raise ValueError(text)
    return Level(n, {"traffic.cars": n, "traffic.pedestrians": n})


register(
    Axis(
        "altitude",
        "the UAV's start height above ground, m (the paper's Figure 3)",
        tuple(_altitude(str(a)) for a in (30, 60, 90, 120)),
        _altitude,
        values_help="or any height in metres",
    )
)
register(
    Axis(
        "annotation",
        "what the UAV draws on the map it shares with the UGV",
        tuple(
            Level(a, team={"annotation": a})
            for a in ("none", "goal", "car_goal", "car_goal_line", "full")
        ),
    )
)
register(
    Axis(
        "backbone",
        "the VLM (litellm model strings, or offline)",
        (),
        lambda model: Level(model, model=model),
        values_help="model strings, given with --models a,b,...",
    )
)


def _appearance_levels() -> tuple[Level, ...]:
    """``fixed`` (every factor off), each factor group of the appearance alone at its
    typical strength (``agc_env.sensors.appearance.STRENGTH``) on the fixed look, and the
    ``varied`` mix."""
    from agc_env.sensors.appearance import FACTOR_GROUPS, STRENGTH

    fixed = {"appearance.distribution": "fixed"}
    return (
        Level("fixed", fixed),
        *(
            Level(g, {**fixed, **{f"appearance.{n}": STRENGTH[n] for n in names}})
            for g, names in FACTOR_GROUPS.items()
        ),
        Level("varied", {"appearance.distribution": "varied"}),
    )


register(
    Axis(
        "appearance",
        "the look: fixed, each factor alone at its typical strength, the varied mix",
        _appearance_levels(),
        methods=DEFAULT_METHODS,  # what the look costs differs by method: all of them
    )
)
register(
    Axis(
        "search",
        "beyond the paper: the UAV's sweep when the target is not in view after the climb",
        tuple(Level(s, team={"uav.search": s}) for s in SEARCHES),
    )
)
register(
    Axis(
        "traffic",
        "moving cars and pedestrians: none, the default moderate density, heavy",
        (_traffic("0"), _traffic("moderate"), _traffic("heavy")),
        _traffic,
        methods=DEFAULT_METHODS,
        values_help="or a density name (light, ...), or N for N cars and N pedestrians",
    )
)
