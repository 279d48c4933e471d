"""Per-domain image statistics that show how the illumination domains differ.

For a set of grayscale images with masks:

* **mean intensity**: the mean grey level over all pixels, divided by 255 (0–1);
* **saturated fraction**: the fraction of all pixels at or above
  :data:`~paidvit.constants.SATURATED_GREY_LEVEL` (250 of 255);
* **shadowed-foreground fraction**: among the spacecraft pixels (mask ≥ 128), the
  fraction that no light reaches directly: the key light is occluded (shadow map) or
  behind the surface, and every fill light is behind the surface too. It comes from the
  renderer (the ``unlit`` map), not from grey levels, so dark materials that are lit
  (solar cells) do not count and lit pixels pushed up by a black level still count.

The generator computes them on each image just before JPEG encoding. Expected
direction *(by design, checked by the tests)*: sunlamp has by far the most saturated and
the most shadowed pixels; lightbox has the highest mean intensity (its raised black
level), almost no saturated and the fewest shadowed pixels; synthetic lies in between.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..constants import SATURATED_GREY_LEVEL


@dataclass(frozen=True)
class ImageCounts:
    """Pixel counts of one image (summable)."""

    pixels: int
    intensity_sum: int
    saturated: int
    foreground: int
    shadowed: int


def image_counts(image: np.ndarray, mask: np.ndarray, unlit: np.ndarray) -> ImageCounts:
    """Counts of one ``(H, W)`` uint8 image, its mask and its unlit map (both ≥ 128 = set)."""
    import cv2

    def at_least(x: np.ndarray, level: int) -> np.ndarray:
        return cv2.threshold(x, level - 1, 255, cv2.THRESH_BINARY)[1]

    fg = at_least(mask, 128)
    return ImageCounts(
        pixels=int(image.size),
        intensity_sum=int(cv2.sumElems(image)[0]),
        saturated=cv2.countNonZero(at_least(image, SATURATED_GREY_LEVEL)),
        foreground=cv2.countNonZero(fg),
        shadowed=cv2.countNonZero(cv2.bitwise_and(fg, at_least(unlit, 128))),
    )


@dataclass(frozen=True)
class DomainStats:
    """The statistics of one domain (see the module docstring)."""

    images: int
    mean_intensity: float
    saturated_fraction: float
    shadowed_fraction: float

    @classmethod
    def from_counts(cls, counts: Iterable[ImageCounts]) -> DomainStats:
        items = list(counts)
        pixels = sum(c.pixels for c in items)
        fg = sum(c.foreground for c in items)
        return cls(
            images=len(items),
            mean_intensity=sum(c.intensity_sum for c in items) / max(pixels, 1) / 255.0,
            saturated_fraction=sum(c.saturated for c in items) / max(pixels, 1),
            shadowed_fraction=sum(c.shadowed for c in items) / max(fg, 1),
        )
