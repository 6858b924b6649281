"""The offline responder's own robustness: camera condition estimated from the image,
the asphalt model, shadow- and cast-tolerant colour words."""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import vlm_synth

import agc_env
from agc_agents.vlm import OfflineVLM, prompts
from agc_agents.vlm.asphalt import AsphaltModel, asphalt_mask, estimate_asphalt
from agc_agents.vlm.offline import OfflineConfig, find_vehicles
from agc_agents.vlm.photometric import (
    PhotometricConfig,
    asphalt_gains,
    estimate,
    noise_sigma,
    normalize,
)
from agc_env.scenario import make_suite

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "benchmarks"))
from haze_undo import clear_and_foggy  # noqa: E402  (the benchmark's frames)


def _scene():
    return vlm_synth.town(seed=3, px_per_m=7.75, target_color="red", other_trucks=2, noise=2.0)


def _cast(img, gains):
    return np.clip(img.astype(np.float32) * np.asarray(gains, np.float32), 0, 255).astype(np.uint8)


def _chroma(img):
    f = img.astype(np.float32) + 1.0
    return f / f.sum(axis=-1, keepdims=True)


def test_a_colour_cast_is_undone_and_a_clean_frame_left_alone():
    scene = _scene()
    warm = _cast(scene.image, (1.08, 1.0, 0.92))
    clean, p = estimate(scene.image), estimate(warm)

    # relative to the frame's own look: red down, blue up
    def balance(e):  # the white balance apart from exposure
        return e.gains[0] / e.gains[1], e.gains[2] / e.gains[1]

    assert balance(p)[0] < balance(clean)[0] - 0.03 and balance(p)[1] > balance(clean)[1] + 0.03
    fixed, _ = normalize(warm)
    assert np.abs(_chroma(fixed) - _chroma(warm)).mean() > 0.005
    dark = _cast(scene.image, (0.7, 0.7, 0.7))
    assert estimate(dark).gains[1] > 1.2  # under-exposure seen by the light surfaces and road


def test_noise_is_measured_and_filtered():
    scene = _scene()
    rng = np.random.default_rng(0)
    noisy = np.clip(scene.image + rng.normal(0, 20, scene.image.shape), 0, 255).astype(np.uint8)
    assert noise_sigma(scene.image) < 4.0
    assert 14.0 < noise_sigma(noisy) < 26.0
    p = estimate(noisy)
    assert p.denoise and noise_sigma(p.apply(noisy)) < 0.7 * noise_sigma(noisy)


def test_reading_again_through_the_correction_undoes_more_of_a_strong_cast():
    """One reading sees only part of a strong cast (its whites are too saturated for the
    white patch); with wb_rounds the estimators read through the correction again and
    come closer to the cast's inverse. A frame one reading calls neutral stays as it is."""
    scene = _scene()
    cast = (1.15, 1.0, 0.82)
    img = _cast(scene.image, cast)

    def balance(config):
        g = estimate(img, config).gains
        return np.array([g[0] / g[1], g[2] / g[1]])

    truth = np.array([1.0 / cast[0], 1.0 / cast[2]])
    once, rounds = balance(PhotometricConfig()), balance(PhotometricConfig(wb_rounds=8))
    assert np.all(np.abs(rounds - truth) < np.abs(once - truth) - 0.03)
    assert estimate(scene.image, PhotometricConfig(wb_rounds=8)) == estimate(scene.image)


def test_the_noise_estimate_is_the_laplacian_filters_every_ninth_response():
    """noise_sigma computes the 3x3 Laplacian only where it reads it; the value is that of
    filtering the whole grey image and keeping every third pixel of every third row."""
    import cv2

    kernel = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    weights = np.sqrt(0.299**2 + 0.587**2 + 0.114**2)
    rng = np.random.default_rng(1)
    scene = _scene().image
    images = [scene, np.clip(scene + rng.normal(0, 9, scene.shape), 0, 255).astype(np.uint8)]
    images += [
        rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for h, w in ((3, 3), (8, 7), (61, 90))
    ]
    for img in images:
        g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
        r = cv2.filter2D(g, -1, kernel)[1:-1:3, 1:-1:3]
        assert noise_sigma(img) == float(np.median(np.abs(r)) / 0.6745 / 6.0 / weights)
    assert noise_sigma(np.zeros((2, 50, 3), np.uint8)) == 0.0


def test_asphalt_model_follows_the_image():
    scene = _scene()
    clean = estimate_asphalt(scene.image)
    assert clean.found and abs(clean.value - max(vlm_synth.ASPHALT)) < 12
    for gains in ((1.08, 1.0, 0.92), (0.92, 1.0, 1.08), (0.7, 0.7, 0.7)):
        img = _cast(scene.image, gains)
        m = estimate_asphalt(img)
        a, b = asphalt_mask(scene.image, clean) > 0, asphalt_mask(img, m) > 0
        assert m.found and (a & b).sum() / (a | b).sum() > 0.8, gains


def test_the_asphalt_model_is_the_darkest_heavy_grey_not_the_largest():
    """A frame where bare, lighter ground outweighs the road (a town's edge, gravel lots):
    the model still finds the asphalt."""
    scene = _scene()
    img = scene.image.copy()
    h, w = img.shape[:2]
    rng = np.random.default_rng(4)
    ground = np.array([118, 112, 98], np.float32) + rng.normal(0, 6, (h, w // 2, 3))
    img[:, : w // 2] = np.clip(ground, 0, 255).astype(np.uint8)
    model = estimate_asphalt(img)
    assert model.found and abs(model.value - max(vlm_synth.ASPHALT)) < 12
    road = (asphalt_mask(img, model) > 0)[:, w // 2 :]
    assert road[scene.road[:, w // 2 :]].mean() > 0.9


def _asphalt_chroma(img):
    m = estimate_asphalt(img)
    return np.array([m.r, m.b]), m


def test_asphalt_gains_bring_the_road_back_to_its_reference_look():
    """A warm, dim light (dusk): the gains read off the asphalt model undo it (its
    chromaticity back to the reference, its brightness up); a frame already in the
    reference look, a hazy one and one whose "asphalt" is brighter than half its light
    surfaces get none."""
    scene = _scene()
    ref, clean = _asphalt_chroma(scene.image)
    config = PhotometricConfig(reference_asphalt=tuple(ref))
    assert asphalt_gains(scene.image, clean, 0.0, config) is None
    dusk = _cast(scene.image, (0.85, 0.75, 0.65))
    before, model = _asphalt_chroma(dusk)
    gains = asphalt_gains(dusk, model, 0.0, config)
    assert gains is not None and gains[2] > gains[1] > gains[0]
    after, fixed = _asphalt_chroma(_cast(dusk, gains))
    assert np.abs(after - ref).max() < 0.2 * np.abs(before - ref).max()
    assert model.value < 60 and abs(fixed.value - config.asphalt_key) < 6
    assert asphalt_gains(dusk, model, 0.2, config) is None  # under haze
    assert asphalt_gains(dusk, model, 0.0, PhotometricConfig(asphalt_balance=False)) is None
    # A "road" brighter than half the frame's light surfaces is paving or concrete.
    pale = np.full_like(scene.image, 120)
    pale[:40] = 200
    paving = AsphaltModel(value=120.0, r=0.36, b=0.30, found=True)
    assert asphalt_gains(pale, paving, 0.0, config) is None
    assert asphalt_gains(pale, paving, 0.0, replace(config, asphalt_max_share=0.7)) is not None


def test_a_white_truck_at_a_warm_dusk_is_found_through_the_road_s_reading_of_the_light():
    """Under a warm, dim light white paint is too saturated and too dark for the white
    patch and the white rule: the grey-pixel and white-patch estimators disagree and leave
    the cast; the asphalt model reads it, and the truck is found."""
    found = {True: 0, False: 0}
    for seed in (1, 2, 3, 4):
        scene = vlm_synth.town(seed=seed, px_per_m=7.75, target_color="white", noise=2.0)
        img = _cast(scene.image, (0.6, 0.5, 0.4))
        h, w = img.shape[:2]
        p = prompts.locate_planar("the white truck", (w, h))
        for on in (True, False):
            config = OfflineConfig(photometric=PhotometricConfig(asphalt_balance=on))
            r = OfflineVLM(config, temperature=0.0).query("locate_planar", p, [img])
            found[on] += r.ok and np.hypot(*np.subtract(r.parsed["point"], scene.target)) < 25
    assert found[True] == 4 and found[False] <= 1


def test_locate_survives_casts_noise_and_a_shadow():
    scene = _scene()
    rng = np.random.default_rng(1)
    h, w = scene.image.shape[:2]
    shadow = scene.image.astype(np.float32)
    half = slice(w // 2, w) if scene.target[0] < w / 2 else slice(0, w // 2)
    shadow[:, half] *= np.array([0.46, 0.48, 0.53], np.float32)  # sky-lit shade elsewhere
    frames = {
        "warm": _cast(scene.image, (1.08, 1.0, 0.92)),
        "cool": _cast(scene.image, (0.92, 1.0, 1.08)),
        "dark": _cast(scene.image, (0.7, 0.7, 0.7)),
        "noise": np.clip(scene.image + rng.normal(0, 20, scene.image.shape), 0, 255).astype(
            np.uint8
        ),
        "shadow": np.clip(shadow, 0, 255).astype(np.uint8),
    }
    vlm = OfflineVLM(temperature=0.0)
    p = prompts.locate_planar("the red truck", (w, h))
    for name, img in frames.items():
        r = vlm.query("locate_planar", p, [img])
        assert r.ok, (name, r.error)
        assert np.hypot(*np.subtract(r.parsed["point"], scene.target)) < 25, name
    raw = OfflineVLM(OfflineConfig(normalize=False), temperature=0.0)
    assert raw.config.camera(frames["warm"]).identity


def test_the_normalisation_is_what_survives_a_cast_and_noise():
    """The same frames without the photometric normalisation lose the target: the
    correction, not the colour rules' slack, carries locate through these conditions."""
    rng = np.random.default_rng(1)
    cases = []
    red = _scene()
    cases.append(("red", red, _cast(red.image, (0.85, 1.0, 1.15))))  # cool, 15 %
    noisy = np.clip(red.image + rng.normal(0, 25, red.image.shape), 0, 255).astype(np.uint8)
    cases.append(("red", red, noisy))
    white = vlm_synth.town(seed=4, px_per_m=7.75, target_color="white", other_trucks=2, noise=2.0)
    cases.append(("white", white, _cast(white.image, (1.15, 1.0, 0.85))))  # warm, 15 %
    on = OfflineVLM(temperature=0.0)
    off = OfflineVLM(OfflineConfig(normalize=False), temperature=0.0)
    for color, scene, img in cases:
        h, w = img.shape[:2]
        p = prompts.locate_planar(f"the {color} truck", (w, h))
        hit = [
            np.hypot(*np.subtract(v.query("locate_planar", p, [img]).parsed["point"], scene.target))
            < 25
            for v in (on, off)
        ]
        assert hit == [True, False], color


def _light(img, rgb, haze=0.0, airlight=(190, 186, 178)):
    """A changed light: per-channel irradiance ``rgb`` (a 4300 K sun, dusk: warm and dim),
    then a contrast loss ``haze`` towards ``airlight`` (fog)."""
    f = img.astype(np.float32) * np.asarray(rgb, np.float32)
    f = f * (1.0 - haze) + np.asarray(airlight, np.float32) * haze
    return np.clip(f + 0.5, 0, 255).astype(np.uint8)


WARM = {"4300 K": ((1.0, 0.9, 0.76), 0.0)}
"""A 4300 K light (RGB irradiance relative to daylight)."""
WARM_HAZY = {**WARM, "4300 K, dim, hazy": ((0.8, 0.7, 0.58), 0.25)}
"""... and the same dimmed to dusk through haze: where a green roof's saturation falls
under an absolute threshold written for clear daylight."""


def test_green_and_white_trucks_are_found_under_a_warm_hazy_light():
    """A green truck is still green under a 4300 K light, dimmed, through haze (its
    saturation falls: the rule takes a paint a person calls green, not only the most
    saturated); a white truck still white under the 4300 K light."""
    vlm = OfflineVLM(temperature=0.0)
    for color, seed, conditions in (("green", 5, WARM_HAZY), ("white", 4, WARM)):
        scene = vlm_synth.town(seed=seed, px_per_m=7.75, target_color=color, other_trucks=2)
        h, w = scene.image.shape[:2]
        p = prompts.locate_planar(f"the {color} truck", (w, h))
        for name, (rgb, haze) in conditions.items():
            img = _light(scene.image, rgb, haze)
            r = vlm.query("locate_planar", p, [img])
            assert r.ok, (color, name, r.error)
            err = np.hypot(*np.subtract(r.parsed["point"], scene.target))
            assert err < 25, (color, name, err)


def test_a_grey_truck_is_not_called_white_under_any_light():
    """A grey truck beside a white one is not white, in daylight or a 4300 K light."""
    scene = vlm_synth.town(seed=4, px_per_m=7.75, target_color="white", other_trucks=0)
    img = scene.image.copy()
    lane = 7.0 * scene.px_per_m
    u = scene.road_centres_u[1] + 0.22 * lane
    v = 0.5 * (scene.road_centres_v[0] + scene.road_centres_v[1])
    assert np.hypot(u - scene.target[0], v - scene.target[1]) > 100
    vlm_synth.draw_truck(img, u, v, scene.px_per_m, False, (150, 150, 154))
    cfg = OfflineConfig()
    conditions = {"daylight": ((1.0, 1.0, 1.0), 0.0), **WARM}
    for name, (rgb, haze) in conditions.items():
        white = find_vehicles(_light(img, rgb, haze), ("white",), cfg)
        near = [np.hypot(c.u - scene.target[0], c.v - scene.target[1]) for c in white]
        assert near and min(near) < 25, name  # white is seen at all
        assert all(np.hypot(c.u - u, c.v - v) > 25 for c in white), name


def test_fog_is_undone_closer_to_the_clear_frame_with_the_airlight_from_the_darkest_pixels():
    """The env's fog seen from 60 m (about 65 % contrast loss), on a procedural town no
    suite uses: the frame undone with the air's colour from the darkest pixels is closer
    to the clear frame than with the colour of the brightest ones (white paint and light
    roofs join those and tint the whole undone frame): over the frames of three tasks
    (``benchmarks/haze_undo.py`` measures it on more towns)."""
    town = agc_env.load_town("procedural:9201")
    errors = []  # per frame: mean absolute difference from the clear frame, grey levels
    for scenario in make_suite(town, n=3, seed=9201, difficulty="easy"):
        clear, foggy = clear_and_foggy(scenario, 0.35)
        assert estimate(foggy).haze > 0.4

        row = []
        for config in (PhotometricConfig(), PhotometricConfig(airlight_from_dark=False)):
            undone = normalize(foggy, config)[0].astype(np.float32)
            row.append(float(np.abs(undone - clear).mean()))
        errors.append(row)
    from_dark, from_bright = np.median(errors, axis=0)
    assert from_dark < 0.95 * from_bright, errors
