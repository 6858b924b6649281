"""Colour grading and haze: one table per frame that follows its factors."""

import numpy as np

from agc_env.sensors.effects import FrameContext
from agc_env.sensors.forward import fog_factor
from agc_env.sensors.grading import ColorGrade, haze_by_altitude, white_balance_gains
from agc_env.sensors.weather import CloudShadows, Haze


def grey(level=100):
    return np.full((8, 8, 3), level, np.uint8)


def ctx(camera="downward", z=60.0):
    pose = (0.0, 0.0, z, 0.0) if camera == "downward" else (0.0, 0.0, 0.0)
    return FrameContext(camera, pose, 100.0)


def test_white_balance_warm_is_red_cool_is_blue_and_neutral_is_one():
    assert np.allclose(white_balance_gains(6500.0), 1.0, atol=1e-6)
    warm, cool = white_balance_gains(4000.0), white_balance_gains(9000.0)
    assert warm[0] > 1 > warm[2] and cool[2] > 1 > cool[0]


def test_exposure_doubles_the_light_per_stop():
    out = ColorGrade(exposure=1.0)(grey(), ctx())
    assert abs(int(out[0, 0, 1]) - 200) <= 2
    assert np.array_equal(ColorGrade()(grey(), ctx()), grey())


def test_fog_hazes_by_altitude_downward_only():
    assert haze_by_altitude(0.4, 80) > haze_by_altitude(0.4, 20) > 0 == haze_by_altitude(0, 80)
    dark = grey(30)
    assert ColorGrade(fog=0.4)(dark.copy(), ctx(z=80))[0, 0, 0] > 100
    assert np.array_equal(ColorGrade(fog=0.4)(dark.copy(), ctx("forward")), dark)


def test_hood_haze_is_the_clear_air_one_without_fog_and_grows_with_fog():
    d = np.array([10.0, 50.0, 150.0])
    assert np.array_equal(Haze(0.0)(d), fog_factor(d))
    assert np.all(Haze(0.5)(d) > Haze(0.1)(d)) and np.all(Haze(0.1)(d) >= fog_factor(d))


def test_cloud_shadows_cover_about_their_share_of_the_ground():
    clouds = CloudShadows(cover=0.3, darken=0.4, seed=3)
    shaded = (clouds.texture < 255 - 0.2 * 255).mean()
    assert 0.15 < shaded < 0.4


def test_the_grade_without_rain_is_its_table_but_for_float32_rounding_and_with_rain_it():
    import cv2

    x = np.arange(256, dtype=np.uint8)
    every_value = np.stack([x, x, x], axis=-1)[None]
    rng = np.random.default_rng(1)
    for wet, bound in ((0.0, 1), (1.0, 0)):
        differ = 0
        for _ in range(200):
            grade = ColorGrade(
                exposure=rng.uniform(-1, 1),
                kelvin=rng.uniform(4000, 9000),
                dusk=rng.uniform(0, 1) * (rng.random() < 0.3),
                wet=wet * rng.uniform(0.05, 1),
                flat=rng.uniform(0, 1),
                fog=rng.uniform(0, 0.8) * (rng.random() < 0.5),
            )
            c = ctx(z=rng.uniform(20, 120))
            got = grade(every_value.copy(), c).astype(int)
            want = cv2.LUT(every_value, grade.table(c)).astype(int)
            assert np.abs(got - want).max() <= bound
            differ += int((got != want).sum())
        # without rain the two are the same but for float32 rounding at a half level
        assert differ / (200 * 768) < 0.001
