"""benchmarks/vlm_robustness.py: its factor specs and where each town's table goes."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import vlm_robustness  # noqa: E402


def test_an_env_factor_is_seeded_exactly_when_it_is_the_varied_mix():
    held = vlm_robustness.env_factor("dry:appearance=varied;appearance.rain=0")
    assert held.seeded and held.env_options == {"appearance": "varied", "appearance.rain": 0}
    assert held.seeded == vlm_robustness.FACTORS["varied"].seeded
    one = vlm_robustness.env_factor("fog:appearance.fog=0.3")
    assert not one.seeded and one.env_options == {"appearance.fog": 0.3}
    for bad in ("fog", ":appearance.fog=0.3", "fog:"):
        with pytest.raises(ValueError, match="NAME:KEY=VALUE"):
            vlm_robustness.env_factor(bad)


def test_each_town_writes_its_own_section():
    assert vlm_robustness.section_name("town10hd") == "robustness"
    assert vlm_robustness.section_name("town01-easy") == "robustness-town01-easy"
