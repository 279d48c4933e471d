"""Photometric augmentation that records what it applied (docs/conventions.md §7, L_illum).

Grayscale crops in ``[0, 1]``, transforms whose every parameter we draw and therefore
know exactly (albumentations would hide them behind its own sampling). Each transform
fires with its probability ``p`` and draws its strength uniformly in ``[low, high]``
from :class:`~paidvit.config.AugmentConfig`. The applied strengths become the
illumination targets, in the fixed order of :data:`ILLUM_TARGET_NAMES`:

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
value (the target of the identity parameter). Transforms run in the order FPM,
brightness, contrast, gamma, flare, erase, blur, motion blur, Gaussian noise, ISO noise,
JPEG.

Drawing and applying are separate: :func:`draw_view_augment` draws everything random
about one view — coins, strengths, the flare's and the erased rectangle's placement,
the motion-blur kernel, the seeds of the noise fields — into a :class:`ViewAugment`;
:func:`apply_view_augment` applies it with numpy/OpenCV (in a DataLoader worker), and
:mod:`paidvit.data.gpu_augment` applies the same draws batched with torch on the
training device. Both paths therefore share the parameter distributions and the
targets exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from ..config import AugmentConfig, TransformConfig
from .fpm import fourier_amplitude_mix

ILLUM_TARGET_NAMES: tuple[str, ...] = (
    "brightness", "contrast", "gamma", "gauss_noise", "iso_noise", "blur", "motion_blur",
    "flare", "erase", "jpeg", "fpm",
)  # fmt: skip
"""The K illumination targets, in the order of the illumination head's outputs."""

IDENTITY_PARAM: dict[str, float] = {
    "brightness": 0.0, "contrast": 1.0, "gamma": 1.0, "gauss_noise": 0.0, "iso_noise": 0.0,
    "blur": 0.0, "motion_blur": 0.0, "flare": 0.0, "erase": 0.0, "jpeg": 100.0, "fpm": 0.0,
}  # fmt: skip
"""The parameter value of each transform that leaves the image unchanged."""

ORDER: tuple[str, ...] = (
    "brightness", "contrast", "gamma", "flare", "erase", "blur", "motion_blur",
    "gauss_noise", "iso_noise", "jpeg",
)  # fmt: skip
"""Application order of the photometric transforms (after FPM)."""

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


def _target(name: str, value: float) -> float:
    return min(max(_TO_TARGET[name](value), 0.0), 1.0)


_NEUTRAL = np.array([_target(n, IDENTITY_PARAM[n]) for n in ILLUM_TARGET_NAMES], np.float32)
_TARGET_INDEX = {name: i for i, name in enumerate(ILLUM_TARGET_NAMES)}


def illum_targets(params: dict[str, float]) -> np.ndarray:
    """Applied parameters (name → value; absent = did not fire) → targets ``(K,)`` float32."""
    out = _NEUTRAL.copy()
    for name, value in params.items():
        out[_TARGET_INDEX[name]] = _target(name, value)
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
    weak = {name: _weaken(getattr(cfg, name), IDENTITY_PARAM[name], s) for name in ORDER}
    fpm = replace(cfg.fpm, p=cfg.fpm.p * s, lambda_max=cfg.fpm.lambda_max * s)
    return replace(cfg, fpm=fpm, **weak)


# --- drawing ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ViewAugment:
    """Everything random about one view's photometric augmentation.

    Attributes:
        applied: transform name → strength, for the transforms that fire (and ``fpm`` → λ);
            the illumination targets are :func:`illum_targets` of it.
        flare: ``(cx, cy, radius, angle_rad)`` of the glint in input pixels, if it fires.
        erase: ``(y0, y1, x0, x1, grey)`` of the filled rectangle (end exclusive), if it fires.
        motion_kernel: ``(n, n)`` float32 line kernel summing to 1, if motion blur fires.
        noise_seeds: ``gauss_noise`` / ``iso_noise`` → the seed of its noise field.
    """

    applied: dict[str, float] = field(default_factory=dict)
    flare: tuple[float, float, float, float] | None = None
    erase: tuple[int, int, int, int, float] | None = None
    motion_kernel: np.ndarray | None = None
    noise_seeds: dict[str, int] = field(default_factory=dict)

    def illum(self) -> np.ndarray:
        """The illumination targets ``(K,)`` float32."""
        return illum_targets(self.applied)


def motion_kernel(length: int, angle_rad: float) -> np.ndarray:
    """``(length, length)`` float32: a 1-px line through the centre at ``angle_rad``, sum 1."""
    kernel = np.zeros((length, length), dtype=np.float32)
    c = (length - 1) / 2
    dx, dy = math.cos(angle_rad) * c, math.sin(angle_rad) * c
    p0 = (round(c - dx), round(c - dy))
    p1 = (round(c + dx), round(c + dy))
    cv2.line(kernel, p0, p1, 1.0, thickness=1)
    return kernel / kernel.sum()


def _flare_place(rng: np.random.Generator, box: Box) -> tuple[float, float, float, float]:
    x1, y1, x2, y2 = box
    side = max(x2 - x1, y2 - y1, 1.0)
    cx, cy = rng.uniform(x1, x2), rng.uniform(y1, y2)
    radius = rng.uniform(0.05, 0.25) * side
    return float(cx), float(cy), float(radius), float(rng.uniform(0.0, math.pi))


def _erase_place(
    rng: np.random.Generator, frac: float, box: Box, shape: tuple[int, int]
) -> tuple[int, int, int, int, float]:
    """A rectangle of ``frac`` of the box area (aspect log-uniform in [1/3, 3]) inside it."""
    h, w = shape
    x1, y1, x2, y2 = (max(box[0], 0.0), max(box[1], 0.0), min(box[2], w), min(box[3], h))
    bw, bh = max(x2 - x1, 1.0), max(y2 - y1, 1.0)
    aspect = math.exp(rng.uniform(math.log(1 / 3), math.log(3)))
    ew = min(math.sqrt(frac * bw * bh * aspect), bw)
    eh = min(frac * bw * bh / ew, bh)
    # a box (nearly) outside the image clamps to less than the rectangle: start at x1/y1
    ex, ey = rng.uniform(x1, max(x1, x2 - ew)), rng.uniform(y1, max(y1, y2 - eh))
    return int(ey), int(math.ceil(ey + eh)), int(ex), int(math.ceil(ex + ew)), float(rng.uniform())


def _strength(name: str, t: TransformConfig, coin: float, fraction: float) -> tuple[bool, float]:
    """Whether a transform fires and its strength ``low + fraction · (high − low)`` (odd
    motion-blur length, integer JPEG quality), from two uniform numbers in [0, 1)."""
    value = t.low + fraction * (t.high - t.low)
    if name == "motion_blur":
        value = float(2 * round((value - 1) / 2) + 1)  # odd: the kernel stays centred
    elif name == "jpeg":
        value = float(round(value))
    return bool(coin < t.p), float(value)


def draw_photometric(
    cfg: AugmentConfig, rng: np.random.Generator, box: Box, shape: tuple[int, int]
) -> ViewAugment:
    """Draw the photometric transforms of one view (no FPM; see :func:`draw_view_augment`)."""
    uniform = rng.random(2 * len(ORDER)).tolist()  # (coin, strength fraction) per transform
    return _draw_photometric(cfg, uniform, rng, box, shape, {})


def _draw_photometric(
    cfg: AugmentConfig,
    uniform: list[float],
    rng: np.random.Generator,
    box: Box,
    shape: tuple[int, int],
    applied: dict[str, float],
) -> ViewAugment:
    """The transforms of ``uniform`` (coin, fraction per transform of :data:`ORDER`) added
    to ``applied``, with the seeds of their sub-generators drawn from ``rng``."""
    seeds = rng.integers(2**63, size=len(ORDER)).tolist()
    extras: dict[str, object] = {"noise_seeds": {}}
    if not cfg.enabled:
        return ViewAugment(applied, noise_seeds={})
    for k, (name, seed) in enumerate(zip(ORDER, seeds, strict=True)):
        fire, value = _strength(name, getattr(cfg, name), uniform[2 * k], uniform[2 * k + 1])
        if not fire or value == IDENTITY_PARAM[name] or (name == "motion_blur" and value < 3):
            continue
        applied[name] = value
        if name == "flare":
            extras["flare"] = _flare_place(np.random.default_rng(seed), box)
        elif name == "erase":
            extras["erase"] = _erase_place(np.random.default_rng(seed), value, box, shape)
        elif name == "motion_blur":
            angle = np.random.default_rng(seed).uniform(0.0, math.pi)
            extras["motion_kernel"] = motion_kernel(int(value), angle)
        elif name in ("gauss_noise", "iso_noise"):
            extras["noise_seeds"][name] = seed  # type: ignore[index]
    return ViewAugment(applied, **extras)  # type: ignore[arg-type]


def draw_view_augment(
    cfg: AugmentConfig,
    rng: np.random.Generator,
    box: Box,
    shape: tuple[int, int],
    fpm_possible: bool = True,
) -> ViewAugment:
    """Draw one view's augmentation: FPM and the photometric transforms.

    Args:
        cfg: probabilities and ranges; with ``cfg.enabled`` False everything is drawn as
            usual but nothing applies (the stream does not depend on it).
        rng: the view's generator. The FPM coin and λ come first, then the coins and
            strengths of the transforms in :data:`ORDER`, then the seeds of their own
            sub-generators (placement, kernel angle, noise field) — all drawn whether or
            not a transform fires, so one transform's probability does not shift the
            others' draws.
        box: the target's box in this crop's pixels (flare and erase stay inside it).
        shape: ``(H, W)`` of the crop.
        fpm_possible: False when there is no FPM partner image.
    """
    uniform = rng.random(2 + 2 * len(ORDER)).tolist()  # one call: the FPM coin, λ, the rest
    fire, lam = uniform[0] < cfg.fpm.p, 0.0 + cfg.fpm.lambda_max * uniform[1]  # = uniform(0, max)
    fpm = cfg.enabled and fire and lam > 0.0 and fpm_possible
    return _draw_photometric(cfg, uniform[2:], rng, box, shape, {"fpm": lam} if fpm else {})


# --- applying (numpy/OpenCV): (image (H, W) float32 in [0, 1], strength, draw) → image ---


def _brightness(x: np.ndarray, b: float, aug: ViewAugment) -> np.ndarray:
    return x + np.float32(b)


def _contrast(x: np.ndarray, c: float, aug: ViewAugment) -> np.ndarray:
    mean = np.float32(x.mean())
    return (x - mean) * np.float32(c) + mean


def _gamma(x: np.ndarray, g: float, aug: ViewAugment) -> np.ndarray:
    return np.power(np.clip(x, 0.0, 1.0), np.float32(g))


def noise_field(seed: int, shape: tuple[int, int]) -> np.ndarray:
    """The standard normal field ``shape`` float32 of a noise transform's seed (numpy path)."""
    return np.random.default_rng(seed).standard_normal(shape, dtype=np.float32)


def _gauss_noise(x: np.ndarray, s: float, aug: ViewAugment) -> np.ndarray:
    return x + np.float32(s) * noise_field(aug.noise_seeds["gauss_noise"], x.shape)


def _iso_noise(x: np.ndarray, a: float, aug: ViewAugment) -> np.ndarray:
    """Sensor-like noise: shot noise ∝ √signal plus read noise, both scaled by ``a``."""
    shot = np.sqrt(np.clip(x, 0.0, 1.0)) * np.float32(0.08 * a)
    read = np.float32(0.02 * a)
    return x + (shot + read) * noise_field(aug.noise_seeds["iso_noise"], x.shape)


def _blur(x: np.ndarray, s: float, aug: ViewAugment) -> np.ndarray:
    return cv2.GaussianBlur(x, (0, 0), sigmaX=s, borderType=cv2.BORDER_REFLECT)


def _motion_blur(x: np.ndarray, n: float, aug: ViewAugment) -> np.ndarray:
    return cv2.filter2D(x, -1, aug.motion_kernel, borderType=cv2.BORDER_REFLECT)


def _flare(x: np.ndarray, peak: float, aug: ViewAugment) -> np.ndarray:
    """A sun glint: a round glow of height ``peak`` and a thin glare streak."""
    h, w = x.shape
    cx, cy, radius, angle = aug.flare  # type: ignore[misc]
    dy = np.arange(h, dtype=np.float32)[:, None] - np.float32(cy)  # (H, 1)
    dx = np.arange(w, dtype=np.float32)[None, :] - np.float32(cx)  # (1, W)
    glow = np.exp(-(dx * dx + dy * dy) / np.float32(2 * radius * radius))
    along = dx * np.float32(math.cos(angle)) + dy * np.float32(math.sin(angle))
    across = dy * np.float32(math.cos(angle)) - dx * np.float32(math.sin(angle))
    length, width = np.float32(4 * radius), np.float32(0.1 * radius)
    streak = np.exp(-((along / length) ** 2) - (across / width) ** 2)
    return x + np.float32(peak) * (glow + np.float32(0.5) * streak)


def _erase(x: np.ndarray, frac: float, aug: ViewAugment) -> np.ndarray:
    y0, y1, x0, x1, grey = aug.erase  # type: ignore[misc]
    out = x.copy()
    out[y0:y1, x0:x1] = grey
    return out


def _jpeg(x: np.ndarray, q: float, aug: ViewAugment) -> np.ndarray:
    as_u8 = (np.clip(x, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", as_u8, [cv2.IMWRITE_JPEG_QUALITY, int(q)])
    assert ok, "cv2.imencode failed on a valid uint8 image"
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE).astype(np.float32) / np.float32(255.0)


_TRANSFORMS: dict[str, Callable[[np.ndarray, float, ViewAugment], np.ndarray]] = {
    "brightness": _brightness, "contrast": _contrast, "gamma": _gamma, "flare": _flare,
    "erase": _erase, "blur": _blur, "motion_blur": _motion_blur, "gauss_noise": _gauss_noise,
    "iso_noise": _iso_noise, "jpeg": _jpeg,
}  # fmt: skip


def apply_view_augment(
    image: np.ndarray,
    aug: ViewAugment,
    partner: Callable[[], np.ndarray] | None = None,
    fpm_window: float = 0.1,
) -> np.ndarray:
    """Apply a drawn augmentation: FPM (with ``partner()``, uint8), then :data:`ORDER`.

    Args:
        image: ``(H, W)`` float32 grayscale in [0, 1] (not modified).
    Returns:
        The augmented ``(H, W)`` float32 image clipped to [0, 1].
    """
    out = image
    if "fpm" in aug.applied:
        out = fourier_amplitude_mix(out, partner(), aug.applied["fpm"], fpm_window)
    for name in ORDER:
        if name in aug.applied:
            out = _TRANSFORMS[name](out, aug.applied[name], aug)
    return np.clip(out, 0.0, 1.0).astype(np.float32, copy=False)


def apply_photometric(
    image: np.ndarray, box: Box, cfg: AugmentConfig, rng: np.random.Generator
) -> tuple[np.ndarray, dict[str, float]]:
    """Draw and apply the photometric transforms (no FPM) to a crop.

    Args:
        image: ``(H, W)`` float32 grayscale in [0, 1] (not modified).
        box: the target's box in this crop's pixels.
        cfg: probabilities and ranges. rng: the view's generator.
    Returns:
        The augmented image and the applied parameters (name → value, fired only).
    """
    aug = draw_photometric(cfg, rng, box, image.shape)
    return apply_view_augment(image, aug), aug.applied


def augment_view(
    image: np.ndarray,
    box: Box,
    cfg: AugmentConfig,
    rng: np.random.Generator,
    partner: Callable[[], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """FPM (with the image ``partner()`` returns, uint8) then the photometric transforms.

    Returns the augmented ``(H, W)`` float32 image in [0, 1] and its illumination
    targets ``(K,)`` (neutral when ``cfg.enabled`` is False).
    """
    aug = draw_view_augment(cfg, rng, box, image.shape, fpm_possible=partner is not None)
    return apply_view_augment(image, aug, partner, cfg.fpm.window), aug.illum()
