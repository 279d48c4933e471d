"""Sensor effects on the image the lens forms: blooming, noise, contrast, response curve.

Applied after the lens (:mod:`paidvit.synth.optics`), in output pixels, in this order:

1. **blooming** — the charge of over-exposed pixels spills along their sensor column
   (a vertical streak whose length grows with the over-exposure);
2. **shot noise** — photon noise, Gaussian with variance ``shot_noise · x`` for a signal
   of ``x`` grey levels, on the target's region (its mask's box with a margin; the dim
   stray light elsewhere gets none, a simplification that keeps the cost per image);
3. **contrast** — ``gain · x + black_level``;
4. **read noise** (Gaussian, σ = ``noise_sigma``) and **column fixed-pattern noise**
   (one offset per sensor column, the same in every image of a size, scaled by
   ``column_noise``);
5. **response curve** — ``y = ((x + ε)^(1/γ) − ε^(1/γ)) / ((1 + ε)^(1/γ) − ε^(1/γ))``
   on ``x, y ∈ [0, 1]``, a gamma with a finite slope at black (ε = :data:`GAMMA_TOE`).

Everything runs on uint8/float32 OpenCV images; random numbers come from the image's own
generator. An all-default :class:`~paidvit.synth.domains.SensorEffects` is the ideal
sensor and returns its input unchanged.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .domains import SensorEffects
from .optics import grow
from .shaders import BLOOM_RANGE

NOISE_MARGIN_PX = 64
NOISE_FIELD_SEED = 20230317
"""Read and shot noise are cut at random offsets out of one fixed Gaussian field per image
size, slightly larger than the image *(choice, for speed: drawing 2.3 M normals per image
cost more than the rest of the sensor model)*; the offsets come from the image's generator."""
COLUMN_NOISE_SEED = 4242
"""The sensor's column offsets (fixed pattern noise) *(a property of the camera)*."""
GAMMA_TOE = 0.01


@lru_cache(maxsize=2)
def _noise_field(shape: tuple[int, int]) -> np.ndarray:
    h, w = shape
    rng = np.random.default_rng(NOISE_FIELD_SEED)
    return rng.standard_normal((h + NOISE_MARGIN_PX, w + NOISE_MARGIN_PX), dtype=np.float32)


def _noise_cut(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """A ``shape`` window of unit Gaussian noise at an offset drawn from ``rng``."""
    h, w = shape
    oy, ox = (int(x) for x in rng.integers(0, NOISE_MARGIN_PX, 2))
    return _noise_field(shape)[oy : oy + h, ox : ox + w]


@lru_cache(maxsize=2)
def _column_pattern(shape: tuple[int, int]) -> np.ndarray:
    """``shape`` float32: one unit-σ offset per column, repeated down the rows."""
    h, w = shape
    offsets = np.random.default_rng(COLUMN_NOISE_SEED).standard_normal(w).astype(np.float32)
    return np.ascontiguousarray(np.broadcast_to(offsets, (h, w)))


@lru_cache(maxsize=64)
def response_lut(gamma: float) -> np.ndarray:
    """``(256,)`` uint8 look-up table of the response curve (module docstring, step 5)."""
    x = np.arange(256, dtype=np.float64) / 255.0
    p, eps = 1.0 / gamma, GAMMA_TOE
    y = ((x + eps) ** p - eps**p) / ((1.0 + eps) ** p - eps**p)
    return np.round(np.clip(y, 0.0, 1.0) * 255.0).astype(np.uint8)


def _blooming(image: np.ndarray, overexposed: np.ndarray, length_frac: float, region):
    """Column charge spill of over-exposed pixels (modifies ``image`` on the region)."""
    import cv2

    h = image.shape[0]
    length = max(3, int(round(length_frac * h)) | 1)  # odd window, pixels
    rows, cols = grow(region, (length, 0), image.shape)
    excess = overexposed[rows, cols].astype(np.float32) * (BLOOM_RANGE / 255.0)  # full wells
    if not excess.any():
        return image
    spill = cv2.boxFilter(excess, -1, (1, length), normalize=False, borderType=cv2.BORDER_CONSTANT)
    image[rows, cols] = cv2.addWeighted(image[rows, cols], 1.0, spill, 255.0, 0.0, dtype=cv2.CV_8U)
    return image


def _shot_noise(image: np.ndarray, strength: float, region, rng: np.random.Generator):
    """Signal-dependent Gaussian noise on the region (modifies ``image``)."""
    import cv2

    rows, cols = grow(region, (0, 0), image.shape)
    block = image[rows, cols]
    if block.size == 0:
        return image
    sigma = cv2.LUT(block, np.sqrt(strength * np.arange(256, dtype=np.float32)))
    noise = cv2.multiply(_noise_cut(image.shape, rng)[rows, cols], sigma)
    image[rows, cols] = cv2.addWeighted(block, 1.0, noise, 1.0, 0.0, dtype=cv2.CV_8U)
    return image


def apply_sensor(
    image: np.ndarray,
    overexposed: np.ndarray,
    effects: SensorEffects,
    rng: np.random.Generator,
    region: tuple[slice, slice] | None = None,
) -> np.ndarray:
    """The grayscale image ``(H, W)`` uint8 the camera records.

    Args:
        image: ``(H, W)`` uint8 irradiance from the lens, clipped to full scale (may be
            modified).
        overexposed: ``(H, W)`` uint8 radiance above full scale, ``/ BLOOM_RANGE``.
        effects: this image's sensor parameters.
        rng: the image's generator (noise).
        region: ``(rows, cols)`` of the target's signal: blooming and shot noise act there
            (None: the whole frame).
    """
    import cv2

    if effects.blooming > 0:
        image = _blooming(image, overexposed, effects.blooming, region)
    if effects.shot_noise > 0:
        image = _shot_noise(image, effects.shot_noise, region, rng)
    if effects.gain != 1.0 or effects.black_level != 0.0:
        image = cv2.convertScaleAbs(image, alpha=effects.gain, beta=effects.black_level)
    if effects.noise_sigma > 0 or effects.column_noise > 0:
        noise = cv2.addWeighted(
            _noise_cut(image.shape, rng), float(effects.noise_sigma),
            _column_pattern(image.shape), float(effects.column_noise), 0.0,
        )  # fmt: skip
        image = cv2.addWeighted(image, 1.0, noise, 1.0, 0.0, dtype=cv2.CV_8U)
    if effects.gamma != 1.0:
        image = cv2.LUT(image, response_lut(round(effects.gamma, 3)))
    return image
