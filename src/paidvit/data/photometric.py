"""Photometric augmentation that records what it applied (docs/conventions.md §7, L_illum).

Plain numpy/OpenCV transforms on a grayscale crop in ``[0, 1]``, so that every applied
parameter is known exactly (albumentations would hide them behind its own sampling).
Each transform fires with its probability ``p`` and draws its strength uniformly in
``[low, high]`` from :class:`~paidvit.config.AugmentConfig`. The applied strengths
become the illumination targets, in the fixed order of :data:`ILLUM_TARGET_NAMES`:

============  ==============================  ==================  =======
name          parameter (units)               target              neutral
============  ==============================  ==================  =======
brightness    additive offset b               0.5 + b             0.5
contrast      factor c about the crop mean    0.5 + ½·log2(c)     0.5
gamma         exponent g (x ↦ x^g)            0.5 + ½·log2(g)     0.5
gauss_noise   std σ (intensity units)         σ / 0.1             0
iso_noise     intensity a (shot+read noise)   a                   0
blur          Gaussian std (input pixels)     σ / 3               0
motion_blur   kernel length (input pixels)    length / 15         0
flare         glow peak (intensity units)     peak                0
erase         erased fraction of the box      fraction / 0.3      0
jpeg          JPEG quality q                  (100 − q) / 100     0
fpm           FPM mixing weight λ             λ                   0
============  ==============================  ==================  =======

Every target is clipped to ``[0, 1]``; a transform that did not fire gives its neutral
value (the target of the identity parameter). Transforms run in the table's order, FPM
first (it is applied by the dataset, see :mod:`paidvit.data.fpm`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import cv2
import numpy as np

from ..config import AugmentConfig, TransformConfig
from .fpm import fourier_amplitude_mix

ILLUM_TARGET_NAMES: tuple[str, ...] = (
    "brightness", "contrast", "gamma", "gauss_noise", "iso_noise", "blur", "motion_blur",
    "flare", "erase", "jpeg", "fpm",
)  # fmt: skip
"""The K illumination targets, in the order of the illumination head's outputs."""

_IDENTITY_PARAM: dict[str, float] = {
    "brightness": 0.0, "contrast": 1.0, "gamma": 1.0, "gauss_noise": 0.0, "iso_noise": 0.0,
    "blur": 0.0, "motion_blur": 0.0, "flare": 0.0, "erase": 0.0, "jpeg": 100.0, "fpm": 0.0,
}  # fmt: skip
"""The parameter value of each transform that leaves the image unchanged."""

_TO_TARGET: dict[str, Callable[[float], float]] = {
    "brightness": lambda b: 0.5 + b,
    "contrast": lambda c: 0.5 + 0.5 * math.log2(c),
    "gamma": lambda g: 0.5 + 0.5 * math.log2(g),
    "gauss_noise": lambda s: s / 0.1,
    "iso_noise": lambda a: a,
    "blur": lambda s: s / 3.0,
    "motion_blur": lambda n: n / 15.0,
    "flare": lambda a: a,
    "erase": lambda f: f / 0.3,
    "jpeg": lambda q: (100.0 - q) / 100.0,
    "fpm": lambda lam: lam,
}

Box = tuple[float, float, float, float]
"""``(x1, y1, x2, y2)`` of the target in crop-input pixels."""


def illum_targets(params: dict[str, float]) -> np.ndarray:
    """Applied parameters (name → value; absent = did not fire) → targets ``(K,)`` float32."""
    out = np.empty(len(ILLUM_TARGET_NAMES), dtype=np.float32)
    for i, name in enumerate(ILLUM_TARGET_NAMES):
        value = params.get(name, _IDENTITY_PARAM[name])
        out[i] = min(max(_TO_TARGET[name](value), 0.0), 1.0)
    return out


def neutral_illum_targets() -> np.ndarray:
    """The targets ``(K,)`` of an unaugmented view."""
    return illum_targets({})


def _weaken(t: TransformConfig, identity: float, scale: float) -> TransformConfig:
    return TransformConfig(
        p=t.p * scale,
        low=identity + (t.low - identity) * scale,
        high=identity + (t.high - identity) * scale,
    )


def weak_augment_config(cfg: AugmentConfig) -> AugmentConfig:
    """The mild augmentation of the weak view (the L_ppc teacher).

    Every probability is multiplied by ``cfg.weak_scale`` and every range is pulled
    towards the identity parameter by the same factor (0 → no augmentation).
    """
    s = cfg.weak_scale
    weak = {name: _weaken(getattr(cfg, name), _IDENTITY_PARAM[name], s)
            for name in ILLUM_TARGET_NAMES if name != "fpm"}  # fmt: skip
    fpm = replace(cfg.fpm, p=cfg.fpm.p * s, lambda_max=cfg.fpm.lambda_max * s)
    return replace(cfg, fpm=fpm, **weak)


# --- the transforms: (image (H, W) float32 in [0, 1], strength, box, rng) → image -------


def _brightness(x: np.ndarray, b: float, box: Box, rng: np.random.Generator) -> np.ndarray:
    return x + np.float32(b)


def _contrast(x: np.ndarray, c: float, box: Box, rng: np.random.Generator) -> np.ndarray:
    mean = np.float32(x.mean())
    return (x - mean) * np.float32(c) + mean


def _gamma(x: np.ndarray, g: float, box: Box, rng: np.random.Generator) -> np.ndarray:
    return np.power(np.clip(x, 0.0, 1.0), np.float32(g))


def _gauss_noise(x: np.ndarray, s: float, box: Box, rng: np.random.Generator) -> np.ndarray:
    return x + np.float32(s) * rng.standard_normal(x.shape, dtype=np.float32)


def _iso_noise(x: np.ndarray, a: float, box: Box, rng: np.random.Generator) -> np.ndarray:
    """Sensor-like noise: shot noise ∝ √signal plus read noise, both scaled by ``a``."""
    shot = np.sqrt(np.clip(x, 0.0, 1.0)) * np.float32(0.08 * a)
    read = np.float32(0.02 * a)
    return x + (shot + read) * rng.standard_normal(x.shape, dtype=np.float32)


def _blur(x: np.ndarray, s: float, box: Box, rng: np.random.Generator) -> np.ndarray:
    return cv2.GaussianBlur(x, (0, 0), sigmaX=s, borderType=cv2.BORDER_REFLECT)


def _motion_kernel(length: int, angle_rad: float) -> np.ndarray:
    kernel = np.zeros((length, length), dtype=np.float32)
    c = (length - 1) / 2
    dx, dy = math.cos(angle_rad) * c, math.sin(angle_rad) * c
    p0 = (round(c - dx), round(c - dy))
    p1 = (round(c + dx), round(c + dy))
    cv2.line(kernel, p0, p1, 1.0, thickness=1)
    return kernel / kernel.sum()


def _motion_blur(x: np.ndarray, n: float, box: Box, rng: np.random.Generator) -> np.ndarray:
    kernel = _motion_kernel(int(n), rng.uniform(0.0, math.pi))
    return cv2.filter2D(x, -1, kernel, borderType=cv2.BORDER_REFLECT)


def _flare(x: np.ndarray, peak: float, box: Box, rng: np.random.Generator) -> np.ndarray:
    """A sun glint inside the box: a round glow of height ``peak`` and a thin glare streak."""
    h, w = x.shape
    x1, y1, x2, y2 = box
    side = max(x2 - x1, y2 - y1, 1.0)
    cx, cy = rng.uniform(x1, x2), rng.uniform(y1, y2)
    radius = rng.uniform(0.05, 0.25) * side
    angle = rng.uniform(0.0, math.pi)
    dy = np.arange(h, dtype=np.float32)[:, None] - np.float32(cy)  # (H, 1)
    dx = np.arange(w, dtype=np.float32)[None, :] - np.float32(cx)  # (1, W)
    glow = np.exp(-(dx * dx + dy * dy) / np.float32(2 * radius * radius))
    along = dx * np.float32(math.cos(angle)) + dy * np.float32(math.sin(angle))
    across = dy * np.float32(math.cos(angle)) - dx * np.float32(math.sin(angle))
    length, width = np.float32(4 * radius), np.float32(0.1 * radius)
    streak = np.exp(-((along / length) ** 2) - (across / width) ** 2)
    return x + np.float32(peak) * (glow + np.float32(0.5) * streak)


def _erase(x: np.ndarray, frac: float, box: Box, rng: np.random.Generator) -> np.ndarray:
    """Fill a rectangle of ``frac`` of the box area, inside the box, with a random grey."""
    h, w = x.shape
    x1, y1, x2, y2 = (max(box[0], 0.0), max(box[1], 0.0), min(box[2], w), min(box[3], h))
    bw, bh = max(x2 - x1, 1.0), max(y2 - y1, 1.0)
    aspect = math.exp(rng.uniform(math.log(1 / 3), math.log(3)))
    ew = min(math.sqrt(frac * bw * bh * aspect), bw)
    eh = min(frac * bw * bh / ew, bh)
    ex, ey = rng.uniform(x1, x2 - ew), rng.uniform(y1, y2 - eh)
    out = x.copy()
    out[int(ey) : int(math.ceil(ey + eh)), int(ex) : int(math.ceil(ex + ew))] = rng.uniform()
    return out


def _jpeg(x: np.ndarray, q: float, box: Box, rng: np.random.Generator) -> np.ndarray:
    as_u8 = (np.clip(x, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", as_u8, [cv2.IMWRITE_JPEG_QUALITY, int(q)])
    assert ok, "cv2.imencode failed on a valid uint8 image"
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE).astype(np.float32) / np.float32(255.0)


_TRANSFORMS: tuple[tuple[str, Callable[..., np.ndarray]], ...] = (
    ("brightness", _brightness), ("contrast", _contrast), ("gamma", _gamma),
    ("flare", _flare), ("erase", _erase), ("blur", _blur), ("motion_blur", _motion_blur),
    ("gauss_noise", _gauss_noise), ("iso_noise", _iso_noise), ("jpeg", _jpeg),
)  # fmt: skip
"""Application order (the targets keep the order of ILLUM_TARGET_NAMES)."""


def apply_photometric(
    image: np.ndarray, box: Box, cfg: AugmentConfig, rng: np.random.Generator
) -> tuple[np.ndarray, dict[str, float]]:
    """Augment a crop and report what was applied.

    Args:
        image: ``(H, W)`` float32 grayscale in [0, 1] (not modified).
        box: the target's box in this crop's pixels (flare and erase stay inside it).
        cfg: probabilities and ranges; ``cfg.enabled`` False returns the image unchanged.
        rng: the view's generator. Every transform draws its coin and strength whether
            or not it fires, so one transform's probability does not shift the others.
    Returns:
        The augmented image ``(H, W)`` float32 clipped to [0, 1], and the applied
        parameters (name → value, only for transforms that fired).
    """
    applied: dict[str, float] = {}
    out = image
    for name, transform in _TRANSFORMS:
        t: TransformConfig = getattr(cfg, name)
        fire = rng.uniform() < t.p
        value = float(rng.uniform(t.low, t.high))
        sub = np.random.default_rng(rng.integers(2**63))
        if name == "motion_blur":
            value = float(2 * round((value - 1) / 2) + 1)  # odd: the kernel stays centred
        elif name == "jpeg":
            value = float(round(value))
        if not (cfg.enabled and fire) or value == _IDENTITY_PARAM[name]:
            continue
        if name == "motion_blur" and value < 3:
            continue
        out = transform(out, value, box, sub)
        applied[name] = value
    return np.clip(out, 0.0, 1.0).astype(np.float32, copy=False), applied


def augment_view(
    image: np.ndarray,
    box: Box,
    cfg: AugmentConfig,
    rng: np.random.Generator,
    partner: Callable[[], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """FPM (with the image ``partner()`` returns, uint8) then :func:`apply_photometric`.

    Returns the augmented ``(H, W)`` float32 image in [0, 1] and its illumination
    targets ``(K,)`` (neutral when ``cfg.enabled`` is False).
    """
    fire = rng.uniform() < cfg.fpm.p
    lam = float(rng.uniform(0.0, cfg.fpm.lambda_max))
    applied: dict[str, float] = {}
    if cfg.enabled and fire and lam > 0.0 and partner is not None:
        image = fourier_amplitude_mix(image, partner(), lam, cfg.fpm.window)
        applied["fpm"] = lam
    image, more = apply_photometric(image, box, cfg, rng)
    return image, illum_targets({**applied, **more})
