"""Lens effects on the distorted radiance: defocus, vignetting, halo, glare streaks,
lens-flare ghosts and veiling glare.

Applied after the distortion remap, in output pixels, before the sensor
(:mod:`paidvit.synth.sensor`):

1. **defocus** — a disc point-spread function whose radius is the thin-lens circle of
   confusion of the target's depth (:func:`defocus_radius_px`), on the spacecraft's
   region (the background is black, so blurring it changes nothing);
2. **vignetting** — the natural cos⁴ fall-off of the off-axis angle times a mechanical
   fall-off ``1 − k·ρ⁴`` (ρ = radius / corner radius), on the same region;
3. **stray light**, computed at 1/:data:`HALO_DOWNSCALE` resolution (it is smooth) from
   the over-exposed radiance and the lamp's direction: the blurred halo (bloom), two
   glare streaks, ghosts (images of the over-exposed regions reflected between lens
   surfaces: point-mirrored through the optical centre at several scales, each a defocused
   disc) and, when the lamp is near the field of view, the lamp's own ghosts along the
   line through the centre and a broad veiling glare; vignetted, enlarged and added.

Everything runs on uint8/float32 OpenCV images.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .domains import OpticsEffects
from .shaders import BLOOM_RANGE

HALO_DOWNSCALE = 8
"""Halo, glare, ghosts and veiling glare are computed at 1/8 resolution (they are smooth)."""
BLOOM_SIGMA_FRAC = 0.012
"""Bloom halo σ as a fraction of the image width."""
GLARE_LENGTH_FRAC = 0.08
"""Glare streak decay length as a fraction of the image width."""
GLARE_SOURCE_CLIP = 255.0
"""Over-exposure above one more full scale adds no more glare *(choice)*."""
GHOSTS: tuple[tuple[float, float, float], ...] = (
    (-0.35, 0.020, 0.10),
    (-0.75, 0.035, 0.05),
    (0.45, 0.015, 0.12),
    (-1.30, 0.060, 0.03),
)
"""Lens-flare ghosts *(choice)*: (position scale through the optical centre, disc radius
as a fraction of the image width, fraction of the source's light)."""
FLARE_FIELD_DEG = (20.0, 45.0)
"""A lamp off the optical axis by less than the second angle causes lamp ghosts and veiling
glare, at full strength up to the first (about the edge of the field of view)."""
LAMP_GHOST_GREY = 120.0
"""Peak grey level of a lamp ghost at full strength, on axis."""
VEILING_GREY = 45.0
"""Peak grey level of the veiling glare at full strength, on axis."""
VEILING_SIGMA_FRAC = 0.6
"""Veiling glare σ as a fraction of the image width."""


@dataclass(frozen=True)
class FrameOptics:
    """The geometry the lens effects need for one frame.

    Attributes:
        K: ``(3, 3)`` output camera matrix (pixels).
        size: ``(width, height)`` of the output image.
        depth_m: the target's depth (camera z of the body origin).
        lamp_dir: ``(3,)`` camera-frame direction to the lamp (the key light).
        region: ``(rows, cols)`` outside which the radiance is 0 (None: anywhere).
    """

    K: np.ndarray
    size: tuple[int, int]
    depth_m: float
    lamp_dir: np.ndarray
    region: tuple[slice, slice] | None = None


def defocus_radius_px(effects: OpticsEffects, depth_m: float, focal_px: float) -> float:
    """Circle-of-confusion radius (pixels) of a point at ``depth_m`` for a thin lens."""
    if effects.aperture_m <= 0:
        return 0.0
    diopters = abs(1.0 / effects.focus_m - 1.0 / max(depth_m, 1e-3))
    return 0.5 * effects.aperture_m * focal_px * diopters


@lru_cache(maxsize=64)
def disc_kernel(radius_px: float) -> np.ndarray:
    """A normalised anti-aliased disc (4×4 supersampled coverage), float32 (cached)."""
    half = int(np.ceil(radius_px))
    offsets = (np.arange(4) + 0.5) / 4 - 0.5
    grid = np.arange(-half, half + 1)
    ys = (grid[:, None] + offsets[None, :]).reshape(-1)
    inside = (ys[:, None] ** 2 + ys[None, :] ** 2) <= radius_px**2
    n = 2 * half + 1
    kernel = inside.reshape(n, 4, n, 4).mean(axis=(1, 3)).astype(np.float32)
    return kernel / kernel.sum()


@lru_cache(maxsize=8)
def _vignetting_maps(key: tuple[float, ...], step: int) -> tuple[np.ndarray, np.ndarray]:
    """``(cos⁴θ, cos⁴θ · ρ⁴)`` float32 over the image (or its ``step`` grid), cached."""
    fx, fy, cx, cy, width, height = key
    v = np.arange(0, height, step, dtype=np.float64) + 0.5 * (step - 1) - cy
    u = np.arange(0, width, step, dtype=np.float64) + 0.5 * (step - 1) - cx
    cos4 = 1.0 / (1.0 + (u[None, :] / fx) ** 2 + (v[:, None] / fy) ** 2) ** 2
    corner2 = max(cx, width - 1 - cx) ** 2 + max(cy, height - 1 - cy) ** 2
    rho4 = ((u[None, :] ** 2 + v[:, None] ** 2) / corner2) ** 2
    return cos4.astype(np.float32), (cos4 * rho4).astype(np.float32)


def vignetting_gain(
    frame: FrameOptics, rows: slice, cols: slice, k: float, step: int = 1
) -> np.ndarray:
    """``(h, w)`` float32 lens transmission cos⁴θ · (1 − k·ρ⁴) on a pixel region.

    θ is the off-axis angle, ρ the radius over the distance from the principal point to
    the farthest image corner. ``step`` > 1 evaluates it at the centres of ``step × step``
    pixel blocks (the halo's grid; ``rows``/``cols`` then index that grid).
    """
    import cv2

    K, (width, height) = frame.K, frame.size
    key = (K[0, 0], K[1, 1], K[0, 2], K[1, 2], float(width), float(height))
    cos4, cos4_rho4 = _vignetting_maps(key, step)
    return cv2.addWeighted(cos4[rows, cols], 1.0, cos4_rho4[rows, cols], -k, 0.0)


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


def _ghosts(source: np.ndarray, strength: float) -> np.ndarray:
    """``source`` (small, grey levels) mirrored through the centre at the ghost scales."""
    import cv2

    h, w = source.shape
    cx, cy = 0.5 * (w - 1), 0.5 * (h - 1)
    out = np.zeros_like(source)
    for scale, radius_frac, weight in GHOSTS:
        M = np.float32([[scale, 0, cx * (1 - scale)], [0, scale, cy * (1 - scale)]])
        image = cv2.warpAffine(source, M, (w, h), flags=cv2.INTER_LINEAR)
        disc = disc_kernel(round(max(radius_frac * w, 0.5), 1))
        out += (strength * weight) * cv2.filter2D(image, -1, disc)
    return out


def _lamp_flare(shape: tuple[int, int], effects: OpticsEffects, frame: FrameOptics):
    """Ghosts and veiling glare of a lamp near the field of view, small grid (grey levels)."""
    h, w = shape
    out = np.zeros((h, w), np.float32)
    d = np.asarray(frame.lamp_dir, np.float64)
    off_axis_deg = np.degrees(np.arccos(np.clip(d[2], -1.0, 1.0)))
    full, none = FLARE_FIELD_DEG
    if off_axis_deg >= none:
        return out
    falloff = min(1.0, (none - off_axis_deg) / (none - full))
    K = frame.K
    lamp = np.array((K[0, 0] * d[0] / d[2] + K[0, 2], K[1, 1] * d[1] / d[2] + K[1, 2]))
    lamp = (lamp + 0.5) / HALO_DOWNSCALE - 0.5  # small-grid pixels
    centre = np.array((0.5 * (w - 1), 0.5 * (h - 1)))
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    for scale, radius_frac, weight in GHOSTS:
        gx, gy = centre + scale * (lamp - centre)
        r = radius_frac * w * 2.0
        dist = np.sqrt((xx - gx) ** 2 + (yy - gy) ** 2)
        disc = np.clip(r + 0.5 - dist, 0.0, 1.0) * (0.6 + 0.4 * np.clip(dist / r, 0.0, 1.0) ** 4)
        out += (effects.ghosts * falloff * LAMP_GHOST_GREY * weight / 0.12) * disc
    sigma = VEILING_SIGMA_FRAC * w
    d2 = (xx - lamp[0]) ** 2 + (yy - lamp[1]) ** 2
    out += (effects.veiling * falloff * VEILING_GREY) * np.exp(-d2 / (2 * sigma * sigma))
    return out


def has_stray_light(effects: OpticsEffects) -> bool:
    """Whether the lens spreads light over the whole frame (halo, glare, ghosts, veiling)."""
    return effects.bloom > 0 or effects.glare > 0 or effects.ghosts > 0 or effects.veiling > 0


def stray_light(
    overexposed: np.ndarray, effects: OpticsEffects, frame: FrameOptics
) -> np.ndarray | None:
    """``(H, W)`` float32 light spread by the lens (grey levels), or None if there is none."""
    import cv2

    if not has_stray_light(effects):
        return None
    h, w = overexposed.shape
    small_size = (max(1, w // HALO_DOWNSCALE), max(1, h // HALO_DOWNSCALE))
    small = cv2.resize(overexposed, small_size, interpolation=cv2.INTER_AREA).astype(np.float32)
    small *= BLOOM_RANGE  # excess radiance over full scale, grey levels
    sigma = BLOOM_SIGMA_FRAC * small_size[0]
    spread = effects.bloom * cv2.GaussianBlur(small, (0, 0), max(sigma, 0.5))
    if effects.glare > 0:
        length = round(GLARE_LENGTH_FRAC * small_size[0], 1)
        kernel = _glare_kernel(length, round(effects.glare_angle_deg) % 180)  # whole degrees
        source = np.minimum(small, GLARE_SOURCE_CLIP)  # streaks saturate, halos do not
        spread += effects.glare * cv2.filter2D(source, -1, kernel) * 4.0
    if effects.ghosts > 0:
        spread += _ghosts(small, effects.ghosts)
    if effects.ghosts > 0 or effects.veiling > 0:
        spread += _lamp_flare(spread.shape, effects, frame)
    if effects.vignetting > 0:
        grid = (slice(0, small_size[1]), slice(0, small_size[0]))
        spread *= vignetting_gain(frame, *grid, effects.vignetting, step=HALO_DOWNSCALE)
    return cv2.resize(spread, (w, h), interpolation=cv2.INTER_LINEAR)


def grow(region: tuple[slice, slice] | None, pad_px: tuple[int, int], shape: tuple[int, int]):
    """``region`` (rows, cols) widened by ``pad_px`` = (rows, cols) within ``shape``."""
    (h, w), (py, px) = shape, pad_px
    if region is None:
        return slice(0, h), slice(0, w)
    rows, cols = region
    return (slice(max(rows.start - py, 0), min(rows.stop + py, h)),
            slice(max(cols.start - px, 0), min(cols.stop + px, w)))  # fmt: skip


def _lens_on_region(image: np.ndarray, effects: OpticsEffects, frame: FrameOptics) -> np.ndarray:
    """Defocus and vignetting of ``image`` (uint8) on ``frame.region`` (in place)."""
    import cv2

    radius = defocus_radius_px(effects, frame.depth_m, frame.K[0, 0])
    pad = int(np.ceil(radius)) + 1
    rows, cols = grow(frame.region, (pad, pad), image.shape)
    region = image[rows, cols]
    if region.size == 0:
        return image
    if radius >= 0.25:
        region = cv2.filter2D(region, -1, disc_kernel(round(radius, 1)))
    if effects.vignetting > 0:
        gain = vignetting_gain(frame, rows, cols, effects.vignetting)
        region = cv2.multiply(region, gain, dtype=cv2.CV_8U)
    image[rows, cols] = region
    return image


def apply_optics(
    radiance: np.ndarray, overexposed: np.ndarray, effects: OpticsEffects, frame: FrameOptics
) -> np.ndarray:
    """The ``(H, W)`` uint8 image the lens forms on the sensor (see the module docstring).

    Args:
        radiance: ``(H, W)`` uint8 exposed radiance clipped to full scale (may be modified).
        overexposed: ``(H, W)`` uint8 radiance above full scale, ``/ BLOOM_RANGE``.
        effects: this image's lens parameters.
        frame: the camera matrix, target depth and lamp direction.
    """
    import cv2

    image = radiance
    if effects.aperture_m > 0 or effects.vignetting > 0:
        image = _lens_on_region(image, effects, frame)
    halo = stray_light(overexposed, effects, frame)
    if halo is not None:
        image = cv2.addWeighted(image, 1.0, halo, 1.0, 0.0, dtype=cv2.CV_8U)
    return image
