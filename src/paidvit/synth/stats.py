"""Per-domain image statistics that show how the illumination domains differ.

For a set of grayscale images with masks:

* **mean intensity**: the mean grey level over all pixels, divided by 255 (0–1);
* **saturated fraction**: the fraction of all pixels at or above
  :data:`~paidvit.constants.SATURATED_GREY_LEVEL` (250 of 255);
* **shadowed-foreground fraction**: among the spacecraft pixels (mask ≥ 128), the
  fraction that no light reaches directly: the key light is occluded (shadow map) or
  behind the surface, and every fill light is behind the surface too. It comes from the
  renderer (the ``unlit`` map), not from grey levels, so dark materials that are lit
  (solar cells) do not count and lit pixels pushed up by a black level still count;
* **contrast**: the Michelson contrast ``(a − b) / (a + b)`` of the mean grey levels of
  the spacecraft (``a``) and of the background ring around it (``b``: pixels between
  :data:`RING_INNER_FRAC` and :data:`RING_OUTER_FRAC` of the image width outside the
  mask, so the Earth, halos, flare and the black level count where they are);
* **visible keypoints**: per image, the Tango keypoints in the image and not hidden by the
  body (:mod:`paidvit.synth.visibility`); **seen keypoints**: those of them whose
  spacecraft pixels within :data:`SEEN_RADIUS_FRAC` of the image width differ in mean
  from the ring's median by at least max(:data:`SEEN_MIN_GREY`, 3 σ/√n) grey levels
  (σ: the ring's standard deviation, n: those pixels) — a corner or tip that stands out
  from its surroundings beyond the noise.

The generator computes them on each image just before JPEG encoding. Expected
direction *(by design, checked by the tests)*: sunlamp has by far the most saturated and
the most shadowed pixels; lightbox has the highest mean intensity (its raised black
level) and nothing saturated; both HIL domains have a lower contrast and fewer seen
keypoints than synthetic, but every domain keeps most keypoints seen.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..constants import SATURATED_GREY_LEVEL

RING_INNER_FRAC, RING_OUTER_FRAC = 0.004, 0.02
"""The background ring: outside the mask dilated by 0.4 % and within 2 % of the image
width (1920 px: 8–38 px) *(choice)*."""
RING_GRID_PX = 480
"""The ring is sampled on a grid of every ``width // 480``-th pixel (1920 px: every 4th)."""
SEEN_RADIUS_FRAC = 0.005
"""Spacecraft pixels within 0.5 % of the image width (at least 1.5 px) of a keypoint."""
SEEN_MIN_GREY = 10.0


@dataclass(frozen=True)
class ImageCounts:
    """Pixel and keypoint counts of one image (summable)."""

    pixels: int
    intensity_sum: int
    saturated: int
    foreground: int
    shadowed: int
    foreground_sum: int = 0
    ring: int = 0
    ring_sum: int = 0
    keypoints_visible: int = 0
    keypoints_seen: int = 0


def _at_least(x: np.ndarray, level: int) -> np.ndarray:
    import cv2

    return cv2.threshold(x, level - 1, 255, cv2.THRESH_BINARY)[1]


def _ring_pixels(fg: np.ndarray, image: np.ndarray, box: tuple[int, int, int, int]):
    """The grey levels of the background ring around the target (module docstring), on a
    grid of every ``step``-th pixel (``step = width // 480``, at least 1)."""
    import cv2

    h, w = fg.shape
    step = max(1, w // RING_GRID_PX)
    inner = max(1, round(RING_INNER_FRAC * w))
    outer = max(inner + 2, round(RING_OUTER_FRAC * w))
    x, y, bw, bh = box
    rows = slice(max(y - outer, 0), min(y + bh + outer, h), step)
    cols = slice(max(x - outer, 0), min(x + bw + outer, w), step)
    distance = cv2.distanceTransform(cv2.bitwise_not(fg[rows, cols]), cv2.DIST_L2, 3)
    ring = (distance * step > inner) & (distance * step <= outer)
    return image[rows, cols][ring]


def _seen(image, fg, uv, visible, ring_pixels) -> int:
    """How many visible keypoints stand out from the background ring (module docstring)."""
    if ring_pixels.size == 0 or not visible.any():
        return 0
    level = float(np.median(ring_pixels))
    noise = float(ring_pixels.std())
    h, w = fg.shape
    radius = max(1.5, SEEN_RADIUS_FRAC * w)
    seen = 0
    for u, v in uv[visible]:
        r0, r1 = max(int(v - radius), 0), min(int(v + radius) + 2, h)
        c0, c1 = max(int(u - radius), 0), min(int(u + radius) + 2, w)
        near = image[r0:r1, c0:c1][fg[r0:r1, c0:c1] > 0]
        threshold = max(SEEN_MIN_GREY, 3.0 * noise / np.sqrt(max(near.size, 1)))
        if near.size and abs(float(near.mean()) - level) >= threshold:
            seen += 1
    return seen


def image_counts(
    image: np.ndarray,
    mask: np.ndarray,
    unlit: np.ndarray,
    keypoints_uv: np.ndarray | None = None,
    keypoints_visible: np.ndarray | None = None,
) -> ImageCounts:
    """Counts of one ``(H, W)`` uint8 image, its mask and its unlit map (both ≥ 128 = set).

    With ``keypoints_uv`` ``(11, 2)`` (pixels) and ``keypoints_visible`` ``(11,)`` bool
    (:func:`~paidvit.synth.visibility.keypoint_visibility`) it also counts the visible and
    the seen keypoints.
    """
    import cv2

    fg = _at_least(mask, 128)
    foreground = cv2.countNonZero(fg)
    foreground_sum, ring_pixels = 0, np.zeros(0, np.uint8)
    if foreground:
        x, y, bw, bh = box = cv2.boundingRect(fg)
        target = (slice(y, y + bh), slice(x, x + bw))
        foreground_sum = round(cv2.mean(image[target], mask=fg[target])[0] * foreground)
        ring_pixels = _ring_pixels(fg, image, box)
    visible = np.zeros(0, bool) if keypoints_visible is None else np.asarray(keypoints_visible)
    return ImageCounts(
        pixels=int(image.size),
        intensity_sum=int(cv2.sumElems(image)[0]),
        saturated=cv2.countNonZero(_at_least(image, SATURATED_GREY_LEVEL)),
        foreground=foreground,
        shadowed=cv2.countNonZero(cv2.bitwise_and(fg, _at_least(unlit, 128))),
        foreground_sum=foreground_sum,
        ring=int(ring_pixels.size),
        ring_sum=int(ring_pixels.sum(dtype=np.int64)),
        keypoints_visible=int(visible.sum()),
        keypoints_seen=_seen(image, fg, keypoints_uv, visible, ring_pixels) if visible.any() else 0,
    )


@dataclass(frozen=True)
class DomainStats:
    """The statistics of one domain (see the module docstring)."""

    images: int
    mean_intensity: float
    saturated_fraction: float
    shadowed_fraction: float
    contrast: float = 0.0
    keypoints_visible: float = 0.0
    """Mean per image."""
    keypoints_seen: float = 0.0
    """Mean per image."""

    @classmethod
    def from_counts(cls, counts: Iterable[ImageCounts]) -> DomainStats:
        items = list(counts)
        n = max(len(items), 1)
        pixels = sum(c.pixels for c in items)
        fg = sum(c.foreground for c in items)
        fg_mean = sum(c.foreground_sum for c in items) / max(fg, 1)
        ring_mean = sum(c.ring_sum for c in items) / max(sum(c.ring for c in items), 1)
        return cls(
            images=len(items),
            mean_intensity=sum(c.intensity_sum for c in items) / max(pixels, 1) / 255.0,
            saturated_fraction=sum(c.saturated for c in items) / max(pixels, 1),
            shadowed_fraction=sum(c.shadowed for c in items) / max(fg, 1),
            contrast=(fg_mean - ring_mean) / max(fg_mean + ring_mean, 1e-9),
            keypoints_visible=sum(c.keypoints_visible for c in items) / n,
            keypoints_seen=sum(c.keypoints_seen for c in items) / n,
        )
