"""EnvConfig: every numeric field refuses nan and inf, and docs/env.md lists every field."""

from __future__ import annotations

import ast
import dataclasses
import math
import re
import typing
from pathlib import Path

import pytest

from agc_env import ConfigError, EnvConfig

DOC = Path(__file__).resolve().parents[2] / "docs" / "env.md"


def fields(obj=None, prefix: str = ""):
    """(dotted name, type hint, default) of every leaf field of EnvConfig, recursively:
    a section added later is covered without a change here."""
    obj = EnvConfig() if obj is None else obj
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            yield from fields(value, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", hints[f.name], value


def is_numeric(hint) -> bool:
    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    return any(a in (int, float) for a in args)


NUMERIC = [name for name, hint, _ in fields() if is_numeric(hint)]


def test_every_numeric_field_is_found():
    # the walk sees the nested camera fields and the Optional ones
    for name in ("time_budget", "success_radius", "reward_arrival", "uav_camera.rate_hz"):
        assert name in NUMERIC
    assert len(NUMERIC) >= 24


@pytest.mark.parametrize("name", NUMERIC)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "nan", "inf"])
def test_non_finite_values_are_refused_naming_the_field(name, bad):
    with pytest.raises(ConfigError, match=rf"^{re.escape(name)}: "):
        EnvConfig.from_dict({name: bad})


def test_finite_values_still_pass():
    cfg = EnvConfig.from_dict(
        {"time_budget": 1e6, "reward_collision": -50.0, "uav_camera.rate_hz": 40, "dt": 0.5}
    )
    assert cfg.time_budget == 1e6 and cfg.reward_collision == -50.0


def test_a_nested_section_added_later_is_checked_too():
    """check_finite walks whatever dataclasses EnvConfig holds: a new section (as the
    traffic and appearance configs will be) is covered without code of its own."""
    from agc_env.config import check_finite

    @dataclasses.dataclass(frozen=True)
    class Traffic:
        density: float = 0.5
        speeds: tuple[float, float] = (5.0, 10.0)

    @dataclasses.dataclass(frozen=True)
    class Outer:
        traffic: Traffic = Traffic()

    check_finite(Outer())
    with pytest.raises(ConfigError, match=r"^traffic\.density: must be a finite number"):
        check_finite(Outer(Traffic(density=math.nan)))
    with pytest.raises(ConfigError, match=r"^traffic\.speeds\[1\]: .*inf"):
        check_finite(Outer(Traffic(speeds=(5.0, math.inf))))


# -- the field table in docs/env.md ----------------------------------------------------------


def doc_table() -> dict[str, str]:
    """field -> default cell of the EnvConfig table in docs/env.md."""
    text = DOC.read_text("utf-8")
    section = text[text.index("## Configuration") :]
    section = section[: section.index("\n## ", 1)]
    rows = re.findall(r"^\| `([\w.]+)` \| `([^`]*)` \| (.+) \|$", section, re.M)
    return {name: default for name, default, _ in rows}


def test_docs_table_lists_every_field_with_its_default():
    table = doc_table()
    expected = {name: default for name, _, default in fields()}
    missing = [
        f"| `{name}` | `{default!r}` | ... |".replace("'", '"')
        for name, default in expected.items()
        if name not in table
    ]
    assert not missing, "add these rows to docs/env.md's EnvConfig table:\n" + "\n".join(missing)
    assert not set(table) - set(expected), f"rows for no field: {set(table) - set(expected)}"
    for name, cell in table.items():
        documented, actual = ast.literal_eval(cell), expected[name]
        if isinstance(actual, float):
            assert documented == pytest.approx(actual, rel=1e-4), name
        else:
            assert documented == actual, name
