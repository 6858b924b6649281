"""`agc-vln ablate appearance`: each factor alone on the fixed look, paired by seed,
recorded as drawn."""

from __future__ import annotations

import json

import pytest

from agc_agents.bench.batch import appearance_variants
from agc_agents.cli import main


def test_the_levels_switch_one_factor_on_at_a_time():
    by = {v.value: v.env_options for v in appearance_variants()}
    assert by["fixed"] == {"appearance.distribution": "fixed"}
    assert by["varied"] == {"appearance.distribution": "varied"}
    assert by["fog"] == {"appearance.distribution": "fixed", "appearance.fog": 0.35}
    assert set(by["sun"]) == {
        "appearance.distribution",
        "appearance.sun_azimuth_deg",
        "appearance.sun_elevation_deg",
    }
    with pytest.raises(ValueError, match="appearance levels are"):
        appearance_variants(["sunny"])


def test_the_sweep_runs_every_method_of_the_default_bench():
    from agc_agents.bench.ablations import get_axis
    from agc_agents.bench.batch import DEFAULT_METHODS

    assert get_axis("appearance").methods == DEFAULT_METHODS


def test_ablate_appearance(tmp_path):
    out = tmp_path / "abl"
    common = ["--episodes", "0", "--runs", "1", "--set", "env.time_budget=4"]
    common += ["--methods", "agc-vln"]  # the axis runs every method by default
    rc = main(
        ["ablate", "appearance", "--values", "fixed,fog", *common, "--executor", "serial"]
        + ["--no-progress", "--out", str(out)]
    )
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary) == ["agc-vln@appearance=fixed", "agc-vln@appearance=fog"]
    records = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    fog = {r["variant"]["value"]: r["config"]["appearance"]["fog"] for r in records}
    assert fog == {"fixed": 0.0, "fog": 0.35}
    assert len({r["seed"] for r in records}) == 1
