"""Fourier amplitude mixing (FPM): another image's illumination, this image's structure.

The crop's spectrum keeps its phase; inside a centred low-frequency square of half-width
``window · min(H, W)`` its amplitude becomes ``(1 − λ)·A + λ·A_other``
(docs/conventions.md §7, after
FDA, Yang & Soatto 2020). The pose labels do not change. The other image comes from the
training set or from ``augment.fpm.extra_dir`` (e.g. unlabeled lightbox/sunlamp images)
and is used whole, decoded at 1/8 scale (its low frequencies are all FPM reads).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy import fft

PARTNER_REDUCTION = 8
"""Decoding reduction of the image whose amplitude is mixed in."""


def low_frequency_window(shape: tuple[int, int], window: float) -> tuple[np.ndarray, np.ndarray]:
    """Row and column index arrays of the mixed square in an ``rfft2`` spectrum of ``shape``.

    Frequencies ``|k_y|, k_x ≤ b`` with ``b = floor(window · min(H, W))``; symmetric in
    ``k_y`` so the mixed spectrum stays Hermitian and its inverse real.
    """
    h, w = shape
    b = max(0, min(math.floor(window * min(h, w)), h // 2 - 1, w // 2 - 1))
    rows = np.r_[0 : b + 1, h - b : h] if b > 0 else np.array([0])
    cols = np.arange(b + 1)
    return rows, cols


def partner_pixels(other: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The partner image ``(h, w)`` uint8 resized to the crop's ``shape = (H, W)``, uint8
    (area averaging when shrinking, bilinear when enlarging)."""
    h, w = shape
    interp = cv2.INTER_AREA if other.shape[0] > h else cv2.INTER_LINEAR
    return cv2.resize(other, (w, h), interpolation=interp)


def fourier_amplitude_mix(
    image: np.ndarray, other: np.ndarray, lam: float, window: float
) -> np.ndarray:
    """Mix ``other``'s low-frequency amplitude into ``image``.

    Args:
        image: ``(H, W)`` float32 in [0, 1].
        other: ``(h, w)`` uint8 image, resized here to ``(H, W)``.
        lam: mixing weight λ in [0, 1] (0 = unchanged).
        window: half-width of the mixed square as a fraction of ``min(H, W)``.
    Returns:
        ``(H, W)`` float32 clipped to [0, 1]; its Fourier phase equals ``image``'s
        wherever the result is not clipped.
    """
    h, w = image.shape
    other = partner_pixels(other, (h, w)).astype(np.float32) / np.float32(255)
    spec = fft.rfft2(image)
    amp_other = np.abs(fft.rfft2(other))
    rows, cols = low_frequency_window((h, w), window)
    block = spec[np.ix_(rows, cols)]
    amp = np.abs(block)
    mixed = (1.0 - lam) * amp + lam * amp_other[np.ix_(rows, cols)]
    phase = np.where(amp > 1e-12, block / np.maximum(amp, 1e-12), 1.0)
    spec[np.ix_(rows, cols)] = mixed * phase
    return np.clip(fft.irfft2(spec, s=(h, w)), 0.0, 1.0).astype(np.float32)
