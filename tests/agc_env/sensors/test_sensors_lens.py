"""The camera's own effects: motion blur with speed, vignetting, shot noise, JPEG."""

import numpy as np

from agc_env.sensors.effects import FrameContext
from agc_env.sensors.lens import Jpeg, MotionBlur, ShotNoise, Vignetting


def checker(h=96, w=128) -> np.ndarray:
    v, u = np.mgrid[0:h, 0:w]
    img = np.where(((u // 4) + (v // 4)) % 2 == 0, 200, 40).astype(np.uint8)
    return np.repeat(img[..., None], 3, axis=2)


def ctx(camera, pose, velocity=None, seed=0):
    return FrameContext(camera, pose, 60.0, np.random.default_rng(seed), 0.0, velocity)


def sharpness(img) -> float:
    return float((np.diff(img[..., 0].astype(float), axis=1) ** 2).mean())


def test_motion_blur_grows_with_speed_and_is_none_when_still():
    blur = MotionBlur(30.0)
    img = checker()
    down = (0.0, 0.0, 20.0, 0.0)
    still = blur(img.copy(), ctx("downward", down, (0.0, 0.0, 0.0, 0.0)))
    assert np.array_equal(still, img)
    slow = blur(img.copy(), ctx("downward", down, (0.0, -15.0, 0.0, 0.0)))  # sideways in image
    fast = blur(img.copy(), ctx("downward", down, (0.0, -40.0, 0.0, 0.0)))
    assert sharpness(fast) < sharpness(slow) < sharpness(img)
    car = blur(img.copy(), ctx("forward", (0.0, 0.0, 0.0), (15.0, 0.0, 0.0, 0.0)))
    assert np.array_equal(car[:48], img[:48]) and not np.array_equal(car[48:], img[48:])
    assert np.array_equal(blur(img.copy(), ctx("forward", (0, 0, 0))), img)  # no velocity


def test_vignetting_darkens_the_corners_not_the_centre():
    img = np.full((60, 80, 3), 200, np.uint8)
    out = Vignetting(0.5)(img.copy(), ctx("forward", (0, 0, 0)))
    assert out[30, 40, 0] >= 198 and out[0, 0, 0] < 120


def test_shot_noise_grows_with_the_signal_and_follows_the_generator():
    img = np.zeros((64, 64, 3), np.uint8)
    img[:, 32:] = 220
    img[:, :32] = 20
    noise = ShotNoise(6.0)
    a = noise(img.copy(), ctx("forward", (0, 0, 0), seed=1)).astype(float)
    b = noise(img.copy(), ctx("forward", (0, 0, 0), seed=1)).astype(float)
    c = noise(img.copy(), ctx("forward", (0, 0, 0), seed=2)).astype(float)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert (a[:, 32:] - 220).std() > 2 * (a[:, :32] - 20).std() > 0


def test_jpeg_compresses_deterministically():
    img = checker()
    a, b = (
        Jpeg(30)(img, ctx("downward", (0, 0, 10, 0))),
        Jpeg(30)(img, ctx("downward", (0, 0, 10, 0))),
    )
    assert np.array_equal(a, b) and not np.array_equal(a, img) and a.shape == img.shape


def test_shot_noise_is_the_banks_noise_times_sigma_saturated():
    from agc_env.sensors.lens import NOISE_BLOCK, NOISE_SCALE, _noise_bank, noise_blocks

    rng = np.random.default_rng(3)
    h, w = NOISE_BLOCK[0] + 40, NOISE_BLOCK[1] + 56  # 2 x 2 blocks, the last ones partial
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    img[:4], img[4:8] = 255, 0  # saturation both ways
    noise = ShotNoise(9.0)
    out = noise(img.copy(), ctx("downward", (0, 0, 30, 0), seed=5))
    up, down = _noise_bank()
    bank = up.astype(float) - down
    z = np.zeros(img.shape)
    blocks = noise_blocks(h, w, np.random.default_rng(5))
    assert len(blocks) == 4 and len({(i, j) for _, _, i, j in blocks}) == 4
    for r, c, i, j in blocks:
        part = z[r : r + NOISE_BLOCK[0], c : c + NOISE_BLOCK[1]]
        part[:] = bank[i : i + part.shape[0], j : j + part.shape[1]]
    sigma4 = np.clip(np.rint(4 * 9.0 * np.sqrt(img / 128.0)), 0, 255)
    want = np.clip(img + np.rint(z * sigma4 / (4 * NOISE_SCALE)), 0, 255)
    assert np.array_equal(out, want.astype(np.uint8))
