"""Post-processing: effects run on a copy of the clean frame, in order, with the frame's
context."""

import numpy as np
import pytest

from agc_env.config import DownwardCameraConfig
from agc_env.sensors import DownwardCamera
from agc_env.sensors.effects import FrameContext, SensorNoise


def test_effects_run_in_order_on_a_copy_of_the_clean_frame(town, raster):
    cam = DownwardCamera(DownwardCameraConfig(width=160, height=120))
    pose = (0.0, 0.0, 60.0, 0.0)
    clean = cam.render(raster, town, [], pose)
    seen = []

    def darker(img, ctx):
        seen.append(ctx)
        return (img // 2).astype(np.uint8)

    def invert(img, ctx):
        return 255 - img

    cam.effects = [darker, invert]
    out = cam.render(raster, town, [], pose)
    assert np.array_equal(out, 255 - clean // 2)
    assert seen[0].camera == "downward" and seen[0].pose == pose and seen[0].focal_px == cam.f
    cam.effects = []
    assert np.array_equal(cam.render(raster, town, [], pose), clean)  # the memo stays clean


def test_an_effect_that_breaks_the_image_is_named(town, raster):
    cam = DownwardCamera(DownwardCameraConfig(width=64, height=48))
    cam.effects = [lambda img, ctx: img.astype(np.float32)]
    with pytest.raises(ValueError, match="float32"):
        cam.render(raster, town, [], (0.0, 0.0, 60.0, 0.0))


def test_sensor_noise_is_drawn_from_the_frame_generator():
    img = np.full((40, 50, 3), 100, np.uint8)
    noise = SensorNoise(5.0)

    def ctx(seed):
        return FrameContext("forward", (0.0, 0.0, 0.0), 100.0, np.random.default_rng(seed))

    a, b, c = noise(img, ctx(1)), noise(img, ctx(1)), noise(img, ctx(2))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert 4.0 < (a.astype(float) - 100).std() < 6.0
    assert DownwardCamera(DownwardCameraConfig(noise_std=3.0)).effects == (SensorNoise(3.0),)
