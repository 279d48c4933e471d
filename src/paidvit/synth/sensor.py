"""Sensor and optics effects on the distorted radiance: bloom, glare, contrast, blur, noise.

Applied after the distortion remap, in output pixels, in this order: bloom and glare
from the over-exposed radiance (the halo and streaks spread light from saturated
highlights into their neighbourhood), contrast (``gain · x + black_level``), Gaussian
optical blur, then additive Gaussian read noise. Everything runs on uint8/float32
OpenCV images; random numbers come from the image's own generator.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .domains import SensorEffects
from .shaders import BLOOM_RANGE

BLOOM_DOWNSCALE = 8
"""Bloom and glare are computed at 1/8 resolution (they are smooth)."""
BLOOM_SIGMA_FRAC = 0.012
"""Bloom halo σ as a fraction of the image width."""
GLARE_LENGTH_FRAC = 0.08
"""Glare streak decay length as a fraction of the image width."""
GLARE_SOURCE_CLIP = 255.0
"""Over-exposure above one more full scale adds no more glare *(choice)*."""
NOISE_MARGIN_PX = 64
NOISE_FIELD_SEED = 20230317
"""Read noise is cut at a random offset out of one fixed Gaussian field per image size,
slightly larger than the image *(choice, for speed: drawing 2.3 M normals per image cost
more than the rest of the sensor model)*; the offset comes from the image's generator."""


@lru_cache(maxsize=2)
def _noise_field(shape: tuple[int, int]) -> np.ndarray:
    h, w = shape
    rng = np.random.default_rng(NOISE_FIELD_SEED)
    return rng.standard_normal((h + NOISE_MARGIN_PX, w + NOISE_MARGIN_PX), dtype=np.float32)


def _add_noise(image: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """``image`` (uint8) plus Gaussian noise of σ = ``sigma`` grey levels, rounded, clipped."""
    import cv2

    h, w = image.shape
    oy, ox = (int(x) for x in rng.integers(0, NOISE_MARGIN_PX, 2))
    noise = _noise_field((h, w))[oy : oy + h, ox : ox + w]
    return cv2.addWeighted(image, 1.0, noise, float(sigma), 0.0, dtype=cv2.CV_8U)


@lru_cache(maxsize=256)
def _glare_kernel(length_px: float, angle_deg: int) -> np.ndarray:
    """A normalised two-streak (cross) kernel with exponential fall-off (cached)."""
    half = max(2, int(np.ceil(3 * length_px)))
    yy, xx = np.mgrid[-half : half + 1, -half : half + 1].astype(np.float32)
    kernel = np.zeros_like(xx)
    for a in np.deg2rad((angle_deg, angle_deg + 90.0)):
        along = xx * np.cos(a) + yy * np.sin(a)
        across = -xx * np.sin(a) + yy * np.cos(a)
        kernel += np.exp(-np.abs(along) / length_px) * np.exp(-(across**2) / 0.5)
    return kernel / kernel.sum()


def _halo(overexposed: np.ndarray, effects: SensorEffects) -> np.ndarray:
    """``(H, W)`` float32 light spread from over-exposed pixels, in grey levels."""
    import cv2

    h, w = overexposed.shape
    small_size = (max(1, w // BLOOM_DOWNSCALE), max(1, h // BLOOM_DOWNSCALE))
    small = cv2.resize(overexposed, small_size, interpolation=cv2.INTER_AREA).astype(np.float32)
    small *= BLOOM_RANGE  # excess radiance over full scale, grey levels
    sigma = BLOOM_SIGMA_FRAC * small_size[0]
    spread = effects.bloom * cv2.GaussianBlur(small, (0, 0), max(sigma, 0.5))
    if effects.glare > 0:
        length = round(GLARE_LENGTH_FRAC * small_size[0], 1)
        kernel = _glare_kernel(length, round(effects.glare_angle_deg) % 180)  # whole degrees
        source = np.minimum(small, GLARE_SOURCE_CLIP)  # streaks saturate, halos do not
        spread += effects.glare * cv2.filter2D(source, -1, kernel) * 4.0
    return cv2.resize(spread, (w, h), interpolation=cv2.INTER_LINEAR)


def apply_sensor(
    radiance: np.ndarray,
    overexposed: np.ndarray,
    effects: SensorEffects,
    rng: np.random.Generator,
) -> np.ndarray:
    """The grayscale image ``(H, W)`` uint8 the camera records.

    Args:
        radiance: ``(H, W)`` uint8 exposed radiance clipped to full scale.
        overexposed: ``(H, W)`` uint8 radiance above full scale, ``/ BLOOM_RANGE``.
        effects: this image's sensor parameters.
        rng: the image's generator (noise).
    """
    import cv2

    image = radiance
    if effects.bloom > 0 or effects.glare > 0:
        halo = _halo(overexposed, effects)
        image = cv2.addWeighted(image, 1.0, halo, 1.0, 0.0, dtype=cv2.CV_8U)
    if effects.gain != 1.0 or effects.black_level != 0.0:
        image = cv2.convertScaleAbs(image, alpha=effects.gain, beta=effects.black_level)
    if effects.blur_sigma_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), effects.blur_sigma_px)
    if effects.noise_sigma > 0:
        image = _add_noise(image, effects.noise_sigma, rng)
    return image
