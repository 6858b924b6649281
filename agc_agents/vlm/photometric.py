"""Photometric normalisation: the offline responder's colour constancy, from the image alone.

A camera in a town delivers the scene through haze, an exposure and a white balance,
and adds sensor noise and compression. The responder's colour rules are defined for a
neutral, normally exposed, haze-free and clean view, so before reading colours it
estimates each of these from the frame itself and undoes it (:func:`estimate`, then
:meth:`Photometric.apply`, which works on the whole frame or on any crop of it):

- noise: the standard deviation of the Laplacian residual (Immerkaer's operator, with
  the median absolute deviation so that edges and texture do not count); above a
  floor, an edge-preserving bilateral filter of matching strength;
- white balance: two estimates must agree. The *grey pixels* (Huo et al. 2006):
  pixels that are nearly neutral after the current correction are assumed grey in the
  scene (asphalt, concrete, road marks); the gains making their mean neutral are
  re-estimated with a shrinking tolerance, so paint and vegetation never vote. The
  *white patch*: the brightest near-neutral pixels are white. A cast both see (in the
  same direction) is corrected by the smaller of the two; one only one sees is scene
  content (a town of warm roofs is not a warm camera) and left alone;
- haze / contrast loss: ``I = J (1 - a) + A a`` with airlight ``A``; the dark channel
  (He et al. 2009: haze-free views have pixels that are nearly black in some channel)
  gives ``a`` from the darkest 0.5 % of the frame beyond the black level a clear view
  reaches (:attr:`PhotometricConfig.black_level`), the brightness of ``A`` from the
  brightest ones and its colour from the darkest (those are near-neutral black in a
  clear view, so under haze they take the air's colour; white paint among the brightest
  would tint the air and, undone, the whole frame);
- exposure: a single gain bringing the brightest surfaces (the 98th percentile of
  luminance) to :attr:`PhotometricConfig.key` (white-patch exposure) and the road
  (the asphalt model's brightness) to :attr:`PhotometricConfig.asphalt_key`, applied
  only when both agree (a town of white roofs is not an over-exposed camera).

The road gives one more reading, used where the colour rules read vehicles
(:func:`asphalt_gains`, after the correction above): asphalt is the one large surface of
known colour in a town seen from above, so the gains that bring the asphalt model's
chromaticity to its reference (:attr:`PhotometricConfig.reference_asphalt`) and its
brightness up to :attr:`PhotometricConfig.asphalt_key` correct what the two white-balance
estimators leave (a cast strong enough to hide the white patch, dusk's dim light).

Each estimate has a tolerance under which nothing is changed, so a frame already in
the reference condition passes through untouched. Shadows are scene content, not a
camera effect: the colour rules deal with them (chromaticity over brightness).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from agc_agents.vlm.asphalt import AsphaltModel, estimate_asphalt
from agc_agents.vlm.channels import channel_max, channel_min

_LUMA = np.array([0.299, 0.587, 0.114], np.float32)
_GREY_WEIGHTS = np.sqrt(0.299**2 + 0.587**2 + 0.114**2)  # noise std of grey / of a channel
DENOISED = 3.0
"""Noise std (grey levels, at the working scale) left after denoising: about what the
texture test and the colour rules see on a clean frame."""


@dataclass(frozen=True)
class PhotometricConfig:
    """Tolerances of :func:`estimate`.

    Attributes:
        noise_floor: per-channel noise std (grey levels) below which nothing is filtered.
        white_balance: correct the white balance where the grey pixels and the white
            patch agree on a cast (:func:`consensus_gains`). Either alone follows scene
            content on this project's renders (from 120 m the grey pixels read warm
            roofs and paving as a 20-25 % cast that is not there).
        reference_grey, reference_white: what the two white-balance estimators read on
            the look the colour rules are written for (the renderer's ``fixed``
            appearance, whose sunlight is warm: white paint renders (235, 235, 230); the
            medians over the 50 published start frames). A cast is a departure from
            these, so the reference look passes through and any other white point is
            brought to it.
        wb_tolerance: channel gains within this of 1 are left alone (fraction).
        wb_max: the largest white-balance correction per channel (fraction).
        wb_rounds: how many times the two estimators read the frame, each time through
            the correction so far, until they agree it is neutral. A strong cast hides
            part of itself: white paint under a warm light is too saturated to pass the
            white patch's grey test, so one reading corrects only part of it.
        key: target luminance of the brightest 2 % of the frame (grey levels: white
            and light surfaces; a high percentile, so that a shadow over much of the
            frame does not read as under-exposure).
        asphalt_key: target brightness (max channel, grey levels) of sunlit asphalt
            (:func:`~agc_agents.vlm.asphalt.estimate_asphalt`). Exposure is corrected
            only where both references call for it, by the smaller correction.
        exposure_tolerance: exposure gains within this of 1 are left alone (fraction).
        exposure_range: the smallest and largest exposure gain applied.
        black_level: the dark channel a clear view reaches (grey levels); haze is
            what lifts it above.
        haze_tolerance: contrast losses below this are left alone (fraction).
        haze_max: the largest contrast loss undone.
        airlight_from_dark: take the airlight's colour from the darkest pixels (under
            haze they show the air's colour: a clear view's darkest pixels are near black
            and neutral) and only its brightness from the brightest ones, which white
            paint and light roofs join (with False, the brightest pixels give both, as in
            He et al.).
        airlight_from_dark_min: the contrast loss from which the darkest pixels' colour
            is the air's: a darkest pixel is ``J (1 - a) + A a``, its own light weighs
            less than the air's from ``a = 0.5`` on. Below, and in a frame without
            near-black pixels whose high dark channel reads as a light haze, their colour
            is their own (or the camera's cast) and the brightest pixels' is kept.
        airlight_tint_max: the darkest pixels' colour is taken for the air's only if no
            channel departs from their mean by more than this (fraction): air is near
            neutral, a stronger tint is their own colour (tree shade, water).
        asphalt_balance: correct the locate view once more from the asphalt model
            (:func:`asphalt_gains`).
        reference_asphalt: the asphalt model's chromaticity ``(r, b)`` on the reference
            look (measured on held-out towns by ``benchmarks/vlm_calibrate.py``).
        asphalt_max_share: the asphalt model is trusted only if its brightness is at most
            this share of the frame's 98th-percentile luminance: asphalt is among a
            town's darkest surfaces, and a model brighter than that found paving or
            concrete, whose colour is not grey.
        asphalt_exposure_max: the largest brightening :func:`asphalt_gains` applies (it
            never darkens: a road brighter than the reference is worn or pale concrete
            more often than over-exposed; a wet road is darker than a dry one under the
            same light, which this reading cannot tell from dim light: docs/vlm.md).
        asphalt_gain_range: the smallest and largest per-channel gain it applies.
    """

    noise_floor: float = 3.0
    white_balance: bool = True
    reference_grey: tuple[float, float, float] = (0.99, 1.0, 1.02)
    reference_white: tuple[float, float, float] = (0.96, 1.0, 1.07)
    wb_tolerance: float = 0.02
    wb_max: float = 0.3
    wb_rounds: int = 1
    key: float = 186.0
    asphalt_key: float = 72.0
    exposure_tolerance: float = 0.08
    exposure_range: tuple[float, float] = (0.5, 2.0)
    black_level: float = 32.0
    haze_tolerance: float = 0.05
    haze_max: float = 0.6
    airlight_from_dark: bool = True
    airlight_from_dark_min: float = 0.5
    airlight_tint_max: float = 0.2
    asphalt_balance: bool = True
    reference_asphalt: tuple[float, float] = (0.3206, 0.3493)
    asphalt_max_share: float = 0.5
    asphalt_exposure_max: float = 1.6
    asphalt_gain_range: tuple[float, float] = (0.7, 1.6)


@dataclass(frozen=True)
class Photometric:
    """An estimated camera condition and its inverse.

    ``gains`` multiply R, G, B after dehazing (white balance times exposure); ``haze``
    is the contrast-loss fraction ``a`` towards ``airlight``; ``noise_sigma`` the
    per-channel noise std at full resolution.
    """

    gains: tuple[float, float, float] = (1.0, 1.0, 1.0)
    haze: float = 0.0
    airlight: tuple[float, float, float] = (255.0, 255.0, 255.0)
    noise_sigma: float = 0.0
    denoise: bool = False

    @property
    def identity(self) -> bool:
        return not self.denoise and self.haze == 0.0 and self.gains == (1.0, 1.0, 1.0)

    def apply(self, image: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """The corrected image (uint8 RGB). ``scale``: how many full-resolution pixels
        one pixel of ``image`` averages (a downscaled copy has less noise)."""
        img = np.ascontiguousarray(image)
        if self.denoise:
            # One 5 x 5 pass about halves the noise; pass again while what is left is
            # above the floor the colour rules tolerate (sigma 20: two passes at 640 px).
            sigma = self.noise_sigma / max(1.0, scale)
            for _ in range(3):
                if sigma <= 1.0:
                    break
                img = cv2.bilateralFilter(img, 5, 2.5 * sigma, 2.0)
                sigma /= 2.0
                if sigma <= DENOISED:
                    break
        if self.haze == 0.0 and self.gains == (1.0, 1.0, 1.0):
            return img
        return cv2.LUT(img, self._lut())

    def with_gains(self, gains) -> Photometric:
        """This correction followed by per-channel ``gains`` (R, G, B)."""
        g = tuple(float(round(a * float(b), 4)) for a, b in zip(self.gains, gains))
        return dataclasses.replace(self, gains=g)  # type: ignore[arg-type]

    def _lut(self) -> np.ndarray:
        """Dehazing and the gains are per channel and affine: one 256-entry table each."""
        x = np.arange(256, dtype=np.float32)[:, None].repeat(3, axis=1)
        if self.haze > 0.0:
            x = (x - np.asarray(self.airlight, np.float32) * self.haze) / (1.0 - self.haze)
        x *= np.asarray(self.gains, np.float32)
        return np.clip(x + 0.5, 0, 255).astype(np.uint8).reshape(256, 1, 3)


def noise_sigma(image: np.ndarray) -> float:
    """Per-channel noise std estimated from the Laplacian residual's median absolute
    value (edges and texture are a minority of pixels and do not move the median)."""
    g = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY).astype(np.int16)
    h, w = g.shape
    if min(h, w) < 3:
        return 0.0

    # The kernel's response at every third pixel of every third row (plenty), from the
    # nine strided neighbour planes: integers throughout, so the same values as
    # filtering the whole image and keeping those.
    def at(dy: int, dx: int) -> np.ndarray:
        return g[1 + dy : h - 1 + dy : 3, 1 + dx : w - 1 + dx : 3]

    r = 4 * at(0, 0) - 2 * (at(-1, 0) + at(1, 0) + at(0, -1) + at(0, 1))
    r += at(-1, -1) + at(-1, 1) + at(1, -1) + at(1, 1)
    return float(np.median(np.abs(r).astype(np.float32)) / 0.6745 / 6.0 / _GREY_WEIGHTS)


def grey_pixel_gains(small: np.ndarray, iters: int = 4) -> tuple[np.ndarray, float]:
    """White-balance gains (G = 1) from the frame's grey pixels, and the share of
    pixels that voted in the last round."""
    px = small.reshape(-1, 3).astype(np.float32)
    hi = channel_max(px)
    usable = (hi > 25.0) & (hi < 245.0)
    gains = np.ones(3, np.float32)
    share = 0.0
    for tol in (0.3, 0.2, 0.14, 0.1)[:iters]:
        c = px * gains
        cmax = channel_max(c)
        sat = (cmax - channel_min(c)) / np.maximum(cmax, 1.0)
        sel = usable & (sat < tol)
        if sel.sum() < max(50, 0.02 * len(px)):
            break
        mean = px[sel].mean(axis=0)
        gains = (mean[1] / np.maximum(mean, 1e-3)).astype(np.float32)
        share = float(sel.mean())
    return gains, share


def white_patch_gains(small: np.ndarray) -> np.ndarray:
    """White-balance gains (G = 1) from the brightest near-neutral pixels (road marks,
    white paint, light concrete: the top 1 % by brightness of those with saturation
    under 0.25)."""
    px = small.reshape(-1, 3).astype(np.float32)
    hi = channel_max(px)
    cand = (hi - channel_min(px)) / np.maximum(hi, 1.0) < 0.25
    if cand.sum() < 100:
        return np.ones(3, np.float32)
    sel = cand & (hi >= np.percentile(hi[cand], 99))
    mean = px[sel].mean(axis=0)
    return (mean[1] / np.maximum(mean, 1e-3)).astype(np.float32)


def consensus_gains(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per channel, the smaller of two corrections when they agree in direction, else
    none: a cast both estimators see is the camera's; one only one sees is content."""
    out = np.ones(3, np.float32)
    for k in range(3):
        da, db = float(a[k]) - 1.0, float(b[k]) - 1.0
        if da * db > 0:
            out[k] = 1.0 + (da if abs(da) < abs(db) else db)
    return out


@dataclass(frozen=True)
class Readings:
    """What :func:`estimate` reads in a frame, before any reference is applied: the
    working copy (about 160 px wide, denoised and dehazed, float RGB) and its raw
    estimates. :func:`estimate` turns them into a :class:`Photometric` against the
    references of a :class:`PhotometricConfig`; ``benchmarks/vlm_calibrate.py`` measures
    those references as the medians of these readings on frames of the reference look."""

    small: np.ndarray  # dehazed, not clipped
    noise_sigma: float
    denoise: bool
    dark_level: float  # the 0.5th percentile of the dark channel (before dehazing)
    haze: float
    airlight: np.ndarray
    grey_gains: np.ndarray  # grey_pixel_gains of the dehazed copy (G = 1)
    white_gains: np.ndarray  # white_patch_gains of the dehazed copy


def _working_copy(image: np.ndarray) -> tuple[np.ndarray, int]:
    """``image`` averaged down by an integer factor ``k`` to about 160 pixels wide, and ``k``
    (the estimators read the light, which varies slowly)."""
    h, w = image.shape[:2]
    k = max(1, int(round(w / 160)))
    return cv2.resize(image, (max(1, w // k), max(1, h // k)), interpolation=cv2.INTER_AREA), k


def read(image: np.ndarray, config: PhotometricConfig | None = None) -> Readings:
    """The raw readings of ``image`` (uint8 RGB), from the image alone."""
    c = config or PhotometricConfig()
    img = np.ascontiguousarray(image)
    sigma = noise_sigma(img)
    denoise = sigma > c.noise_floor
    small, k = _working_copy(img)
    if denoise:
        small = Photometric(noise_sigma=sigma, denoise=True).apply(small, scale=k)
    f = small.astype(np.float32)
    # Haze first (it adds a near-neutral offset the white balance would otherwise see).
    dark = channel_min(f)
    d = float(np.percentile(dark, 0.5))
    top = dark >= np.percentile(dark, 99.5)
    air = f[top].mean(axis=0) if top.any() else np.full(3, 255.0, np.float32)
    a_lum = float(air.mean())
    haze = 0.0
    if a_lum > c.black_level + 20.0:
        haze = max(0.0, (d - c.black_level) / (a_lum - c.black_level))
        haze = min(haze, c.haze_max) if haze >= c.haze_tolerance else 0.0
    if haze >= c.airlight_from_dark_min and c.airlight_from_dark:
        # The airlight's colour from the darkest pixels (a clear view's darkest are near
        # black and neutral, so under haze they take the airlight's colour); the brightest
        # ones, which white paint and roofs join, give only its brightness.
        low = dark <= d
        if low.any():
            chroma = f[low].mean(axis=0) - c.black_level * (1.0 - haze)
            if np.all(chroma > 0):
                chroma = chroma / float(chroma.mean())
                # air is near-neutral (haze, fog, glare); a tint beyond that is the dark
                # pixels' own colour (tree shade, water), not the air's
                if np.all(np.abs(chroma - 1.0) <= c.airlight_tint_max):
                    air = (chroma * a_lum).astype(np.float32)
    if haze > 0.0:
        f = (f - air * haze) / (1.0 - haze)
    balanced = np.clip(f, 0, 255)
    return Readings(
        small=f,
        noise_sigma=sigma,
        denoise=denoise,
        dark_level=d,
        haze=haze,
        airlight=air,
        grey_gains=grey_pixel_gains(balanced)[0],
        white_gains=white_patch_gains(balanced),
    )


def estimate(image: np.ndarray, config: PhotometricConfig | None = None) -> Photometric:
    """The camera condition of ``image`` (uint8 RGB), from the image alone."""
    c = config or PhotometricConfig()
    r = read(image, c)
    wb = np.ones(3, np.float32)
    if c.white_balance:
        ref_grey = np.asarray(c.reference_grey, np.float32)
        ref_white = np.asarray(c.reference_white, np.float32)
        grey, white = r.grey_gains, r.white_gains
        for k in range(max(1, c.wb_rounds)):
            if k:  # read again through the correction so far
                seen = np.clip(r.small * wb, 0, 255)
                grey, white = grey_pixel_gains(seen)[0], white_patch_gains(seen)
            step = consensus_gains(grey / ref_grey, white / ref_white)
            if np.all(np.abs(step - 1.0) <= c.wb_tolerance):
                break
            wb = np.clip(wb * step, 1.0 - c.wb_max, 1.0 + c.wb_max).astype(np.float32)
    if np.all(np.abs(wb - 1.0) <= c.wb_tolerance):
        wb = np.ones(3, np.float32)
    balanced = np.clip(r.small * wb, 0, 255)
    white = float(np.percentile(balanced @ _LUMA, 98))
    road = estimate_asphalt(balanced.astype(np.uint8))
    # Two references must agree: the light surfaces and the road. A frame of bright roofs
    # (or of a pale road) moves only one of them; the camera's exposure moves both.
    gain = 1.0
    if road.found:
        by_white, by_road = c.key / max(white, 1.0), c.asphalt_key / max(road.value, 1.0)
        if min(by_white, by_road) > 1.0 + c.exposure_tolerance:
            gain = min(by_white, by_road)
        elif max(by_white, by_road) < 1.0 - c.exposure_tolerance:
            gain = max(by_white, by_road)
    gain = float(np.clip(gain, *c.exposure_range))
    gains = tuple(float(round(g, 4)) for g in wb * gain)
    return Photometric(
        gains=gains,  # type: ignore[arg-type]
        haze=round(r.haze, 4),
        airlight=tuple(float(a) for a in r.airlight),  # type: ignore[arg-type]
        noise_sigma=r.noise_sigma,
        denoise=r.denoise,
    )


def asphalt_gains(
    rgb: np.ndarray, model: AsphaltModel, haze: float, config: PhotometricConfig | None = None
) -> np.ndarray | None:
    """Per-channel gains (R, G, B) that bring ``model``, the asphalt model of ``rgb``
    (uint8, already through :func:`estimate`'s correction), to the reference look: its
    chromaticity to :attr:`~PhotometricConfig.reference_asphalt`, its brightness up to
    :attr:`~PhotometricConfig.asphalt_key`. None when there is nothing to correct or the
    model is not to be trusted: not found, under haze (dehazing leaves the road's colour
    uncertain), or brighter than :attr:`~PhotometricConfig.asphalt_max_share` of the
    frame's light surfaces."""
    c = config or PhotometricConfig()
    if not c.asphalt_balance or not model.found or haze > 0.0:
        return None
    luma = cv2.cvtColor(_working_copy(rgb)[0], cv2.COLOR_RGB2GRAY)
    if model.value > c.asphalt_max_share * float(np.percentile(luma, 98)):
        return None
    ref_r, ref_b = c.reference_asphalt
    seen = np.array([model.r, 1.0 - model.r - model.b, model.b])
    gains = np.array([ref_r, 1.0 - ref_r - ref_b, ref_b]) / seen
    gains = gains / gains[1]
    gains = gains * float(
        np.clip(c.asphalt_key / max(model.value, 1.0), 1.0, c.asphalt_exposure_max)
    )
    gains = np.clip(gains, *c.asphalt_gain_range)
    if np.all(np.abs(gains - 1.0) <= c.wb_tolerance):
        return None
    return gains


def normalize(
    image: np.ndarray, config: PhotometricConfig | None = None
) -> tuple[np.ndarray, Photometric]:
    """``image`` with its estimated camera condition undone, and the estimate."""
    p = estimate(image, config)
    return (image if p.identity else p.apply(image)), p
