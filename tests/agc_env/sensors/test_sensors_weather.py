"""Weather's ground patterns, sampled on a coarse grid of the frame, stay within a few
levels of the same patterns sampled at every pixel."""

import cv2
import numpy as np
import pytest

from agc_env.config import DownwardCameraConfig
from agc_env.sensors import DownwardCamera
from agc_env.sensors.effects import FrameContext
from agc_env.sensors.weather import CloudShadows, WetGround, _ground_to_texture, _warp

DOWN = DownwardCameraConfig(width=640, height=480)


@pytest.fixture(scope="module")
def frame(town, raster):
    cam = DownwardCamera(DOWN)
    pose = (3.0, -2.0, 40.0, 0.4)
    return cam.render(raster, town, [], pose), FrameContext("downward", pose, cam.f, time=7.0)


def per_pixel(tiled, ctx, size, metres_per_px, shift) -> np.ndarray:
    """The texture sampled at every frame pixel (the reference)."""
    return _warp(tiled, _ground_to_texture(ctx, size, metres_per_px, shift), size)


def differences(a: np.ndarray, b: np.ndarray) -> tuple[int, float]:
    d = np.abs(a.astype(int) - b)
    return int(d.max()), float(d.mean())


def test_cloud_shadows_sampled_coarsely_are_within_a_few_levels(frame):
    img, ctx = frame
    clouds = CloudShadows(cover=0.5, darken=0.4, seed=3)
    keep = per_pixel(clouds.tiled, ctx, img.shape[:2], clouds._metres_per_px, (28.0, 10.5))
    want = cv2.multiply(img, cv2.merge([keep, keep, keep]), scale=1 / 255.0)
    got = clouds(img.copy(), ctx)
    worst, mean = differences(got, want)
    assert not np.array_equal(got, img) and worst <= 12 and mean < 0.2


def test_puddles_sampled_coarsely_are_within_a_few_levels(frame):
    img, ctx = frame
    wet = WetGround(rain=0.9, seed=4)
    h, w = img.shape[:2]
    # the per-pixel formula: image + a (sky - image), a = k min(puddle, grey ground)
    puddle = per_pixel(wet.tiled, ctx, (h, w), 0.5, (0.0, 0.0))
    small = cv2.resize(img, (w // 4, h // 4), interpolation=cv2.INTER_AREA).astype(int)
    grey = (small.max(axis=2) - small.min(axis=2) < 24) & (small.max(axis=2) < 125)
    ground = cv2.resize(grey.astype(np.uint8) * 255, (w, h), interpolation=cv2.INTER_LINEAR)
    a = np.minimum(puddle, ground)[..., None] * (0.45 * min(1.0, 0.4 + wet.rain) / 255.0)
    want = np.clip(np.rint(img + a * (np.asarray(wet.sky, float) - img)), 0, 255)
    got = wet(img.copy(), ctx)
    worst, mean = differences(got, want)
    assert (np.abs(got.astype(int) - img) > 8).mean() > 0.01  # puddles there
    assert worst <= 24 and mean < 0.5
