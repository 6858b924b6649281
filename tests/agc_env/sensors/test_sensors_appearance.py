"""The appearance draw: each factor changes the frames, a seed reproduces them, the
``fixed`` look is the renderer's own, and the draw follows the config."""

import dataclasses

import numpy as np
import pytest

from agc_env.config import AppearanceConfig, DownwardCameraConfig, ForwardCameraConfig
from agc_env.seeding import stream
from agc_env.sensors import DownwardCamera, ForwardCamera
from agc_env.sensors.appearance import FACTOR_GROUPS, NEUTRAL, STRENGTH, WEATHER, draw
from agc_env.sensors.lighting import DEFAULT
from agc_env.town.model import Vehicle

DOWN = DownwardCameraConfig(width=128, height=96)
FWD = ForwardCameraConfig(width=128, height=72)
TRUCK = Vehicle(4.0, 3.0, 0.3, 6.5, 2.4, 3.0, (196, 30, 32), "red", "truck")


def frames(town, raster, conditions, time=12.0):
    """Both cameras' frames (downward at 40 m, forward on the town's first road) under
    ``conditions``, the frame generator seeded 0."""
    down, fwd = DownwardCamera(DOWN), ForwardCamera(FWD)
    out = []
    for cam, pose, vx in (
        (down, (0.0, 0.0, 40.0, 0.0), (4.0, 1.0, 0.0, 0.0)),
        (fwd, (-20.0, 0.0, 0.0), (9.0, 0.0, 0.0, 0.3)),
    ):
        conditions.apply(cam)
        cam.time, cam.velocity = time, vx
        out.append(cam.render(raster, town, [TRUCK], pose, rng=np.random.default_rng(0)))
    return out


@pytest.fixture(scope="module")
def neutral(town, raster):
    return frames(town, raster, NEUTRAL)


def test_fixed_is_the_renderers_own_look(town, raster, neutral):
    cond = draw(AppearanceConfig("fixed"), stream(7, "appearance"))
    assert cond == NEUTRAL and cond.lighting is DEFAULT and cond.effects("forward") == []
    down, fwd = DownwardCamera(DOWN), ForwardCamera(FWD)  # as built: no appearance applied
    truck = TRUCK
    plain = [
        down.render(raster, town, [truck], (0.0, 0.0, 40.0, 0.0)),
        fwd.render(raster, town, [truck], (-20.0, 0.0, 0.0)),
    ]
    assert all(np.array_equal(a, b) for a, b in zip(frames(town, raster, cond), plain))


@pytest.mark.parametrize("factor", sorted(set(FACTOR_GROUPS) - {"paint"}))
def test_each_factor_changes_the_frames_and_a_seed_reproduces_them(town, raster, neutral, factor):
    cfg = AppearanceConfig("fixed", **{k: STRENGTH[k] for k in FACTOR_GROUPS[factor]})
    a = draw(cfg, stream(3, "appearance"))
    b = draw(cfg, stream(3, "appearance"))
    assert a == b
    fa, fb = frames(town, raster, a), frames(town, raster, b)
    assert all(np.array_equal(x, y) for x, y in zip(fa, fb))
    changed = [not np.array_equal(x, n) for x, n in zip(fa, neutral)]
    if factor == "sun":  # shadows move in both views
        assert all(changed)
    else:
        assert any(changed), factor


def test_varied_draws_differ_by_seed_and_follow_the_weather_mix():
    cfg = AppearanceConfig()
    draws = [draw(cfg, stream(s, "appearance")) for s in range(400)]
    assert draws[0] == draw(cfg, stream(0, "appearance"))
    assert len({d.sun_azimuth_deg for d in draws}) == 400
    share = {w: sum(d.weather == w for d in draws) / 400 for w in WEATHER}
    for w, p in WEATHER.items():
        assert abs(share[w] - p) < 0.07, (w, share[w])
    assert all(d.rain > 0 for d in draws if d.weather == "rain")
    assert all(0 < d.sun_elevation_deg <= 70 for d in draws)


def test_a_set_factor_holds_and_leaves_the_others_drawn():
    base = draw(AppearanceConfig(), stream(5, "appearance"))
    foggy = draw(AppearanceConfig(fog=0.3), stream(5, "appearance"))
    assert foggy.fog == 0.3 and foggy.weather == "fog"
    same = {k for k, v in dataclasses.asdict(base).items() if getattr(foggy, k) == v}
    assert same >= {"sun_azimuth_deg", "exposure", "rain", "seed", "jpeg_quality"}
    dusk = draw(AppearanceConfig("fixed", dusk=1.0), stream(5, "appearance"))
    assert dusk.sun_elevation_deg < 12 and dusk.lighting != DEFAULT


def test_cloud_shadows_drift_with_time(town, raster):
    cond = dataclasses.replace(NEUTRAL, overcast=0.5, seed=11)
    early, late = frames(town, raster, cond, time=0.0), frames(town, raster, cond, time=40.0)
    assert not np.array_equal(early[0], late[0])


def test_fog_hides_more_from_higher_up(town, raster):
    cond = dataclasses.replace(NEUTRAL, fog=0.4)
    cam = DownwardCamera(DOWN)
    cond.apply(cam)
    low = cam.render(raster, town, [], (0.0, 0.0, 20.0, 0.0)).astype(float)
    high = cam.render(raster, town, [], (0.0, 0.0, 80.0, 0.0)).astype(float)
    assert high.std() < low.std()
