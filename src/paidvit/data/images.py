"""Image and mask decoding, the one warp per view, and the target outline from a mask.

An :class:`ImageSource` is a decoded array together with the affine that maps
full-image pixels onto its pixels: a full decode (identity), a reduced-scale JPEG decode
(libjpeg DCT scaling, as ``cv2.IMREAD_REDUCED_GRAYSCALE_r``, pixel map
``u' = (u + 0.5)/r − 0.5``), the part of one that a sample's warps read
(:func:`read_gray_region`) or a crop cache region. Decoding is strict
(:mod:`paidvit.data.decoding`). :func:`warp` composes the inverse of the view's full-image
→ input affine with the source's own map (output pixel → decoded pixel), so every view is
resampled exactly once from whatever was decoded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import Tensor

from ..files import regular_file
from ..geometry import compose_affine_np, invert_affine_np, resize_affine
from .decoding import decode_gray, decode_gray_region, read_header

REDUCTIONS: tuple[int, ...] = (1, 2, 4, 8)
"""Decoding scale denominators of libjpeg's DCT scaling (JPEG; other formats are resized)."""
MASK_THRESHOLD = 128
"""Mask pixels ≥ this are foreground (docs/conventions.md §3)."""
_REDUCED = {r: resize_affine(torch.tensor(1.0 / r, dtype=torch.float64)) for r in REDUCTIONS}
"""The pixel map of each decoding reduction (shared, never written)."""


@dataclass(frozen=True)
class ImageSource:
    """Decoded pixels and where they sit in the full image.

    Attributes:
        pixels: ``(h, w)`` uint8 grayscale (or a 0/255 mask).
        from_image: ``(2, 3)`` float64 affine, full-image pixels → the decode's pixel grid.
        origin: ``(x, y)`` the grid position of ``pixels[0, 0]``: ``(0, 0)`` for a whole
            decode, the region's corner for a decode of only a region
            (:func:`read_gray_region`). Integers, so a warp's arithmetic stays exact.
    """

    pixels: np.ndarray
    from_image: Tensor
    origin: tuple[int, int] = (0, 0)


def reduction_for(min_crop_side_px: float, out_size: int) -> int:
    """The largest decoding reduction r that still gives ≥ 1 decoded pixel per input pixel.

    A crop of side ``s`` resampled to ``out_size`` needs ``s / r ≥ out_size``.
    """
    return max(r for r in REDUCTIONS if r == 1 or r * out_size <= min_crop_side_px)


def read_gray(path: Path, reduction: int = 1) -> ImageSource:
    """Decode a grayscale image at ``1/reduction`` scale, strictly
    (:func:`~paidvit.data.decoding.decode_gray`); :class:`UserError` if unreadable."""
    return ImageSource(decode_gray(path, reduction), _REDUCED[reduction])


def read_gray_region(path: Path, reduction: int, box: tuple[float, ...]) -> ImageSource:
    """What :func:`read_gray` gives, decoded only where a bilinear warp reads inside ``box``.

    ``box`` = ``(u0, v0, u1, v1)``, full-image pixel coordinates of the points the warps
    sample (:func:`footprint`). The decoded region holds every pixel a bilinear sample of
    a point in the box reads, with one pixel to spare for the warp's fixed-point
    rounding; pixels outside it are left undecoded (a warp that stays inside the box
    cannot tell). Strict, :class:`UserError` if unreadable
    (:func:`~paidvit.data.decoding.decode_gray_region`).
    """
    if not all(math.isfinite(c) for c in box):
        return read_gray(path, reduction)
    s = 1.0 / reduction
    off = 0.5 * s - 0.5  # u' = (u + 0.5)/r - 0.5 (geometry.resize_affine)
    u0, v0, u1, v1 = (c * s + off for c in box)
    region = (math.floor(u0) - 1, math.floor(v0) - 1, math.floor(u1) + 3, math.floor(v1) + 3)
    pixels, origin = decode_gray_region(path, reduction, region)
    return ImageSource(pixels, _REDUCED[reduction], origin)


def footprint(image_to_out: list[Tensor], out_size: int) -> tuple[float, float, float, float]:
    """``(u0, v0, u1, v1)``: the full-image box of the points that warps of the affines
    ``image_to_out`` (full image → ``out_size``² output pixels) sample — where the output
    pixel centres 0 … ``out_size − 1`` land."""
    n = out_size - 1.0
    corners = np.array([[0.0, n, 0.0, n], [0.0, 0.0, n, n], [1.0, 1.0, 1.0, 1.0]])
    points = np.concatenate([invert_affine_np(A.numpy()) @ corners for A in image_to_out], 1)
    lo, hi = points.min(axis=1), points.max(axis=1)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def read_mask(path: Path) -> np.ndarray:
    """A mask file as a ``(H, W)`` uint8 array of 0 and 255 (binarised at 128)."""
    raw = decode_gray(path)
    return cv2.threshold(raw, MASK_THRESHOLD - 1, 255, cv2.THRESH_BINARY)[1]


def image_size_from_header(
    path: Path, decode: bool = False, root: Path | None = None
) -> tuple[int, int]:
    """``(W, H)`` of an image from its header; with ``decode`` also decode it fully and
    strictly (a truncated or corrupt file is an error, :mod:`paidvit.data.decoding`).
    Raises :class:`UserError` if unreadable, damaged, too large, not a regular file, or
    (with ``root``) outside that resolved dataset root."""
    regular_file(path, "image", missing="file missing", root=root)
    size = read_header(path).size
    if decode:
        decode_gray(path)
    return size


def mask_outline(mask: np.ndarray, hull: bool = True) -> np.ndarray | None:
    """Convex hull ``(N, 2)`` float64 of the foreground pixel centres, or None if empty.

    Built from the leftmost and rightmost foreground pixel of each row: every extreme
    point of the mask in any direction is among them, so the hull gives the exact box of
    the mask in any rotated frame. ``hull=False`` returns the 4 corners of the bounding
    rectangle instead (the same box in the image's own frame, without the hull's cost).
    """
    x0, y0, w, h = cv2.boundingRect(mask)
    if w == 0:
        return None
    if not hull:
        x1, y1 = x0 + w - 1, y0 + h - 1
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
    box = mask[y0 : y0 + h, x0 : x0 + w] > 0  # (h, w)
    rows = np.flatnonzero(box.any(axis=1))
    band = box[rows]
    left = band.argmax(axis=1)
    right = w - 1 - band[:, ::-1].argmax(axis=1)
    points = np.concatenate((np.stack((left, rows), 1), np.stack((right, rows), 1)))
    hull = cv2.convexHull(points.astype(np.float32)).reshape(-1, 2)
    return hull.astype(np.float64) + (x0, y0)


_MAP_GRID = 1024.0
"""The output → source map is rounded to 1/1024 px (OpenCV interpolates at 1/32 px)."""


def warp(source: ImageSource, image_to_out: Tensor, out_size: int) -> np.ndarray:
    """Resample ``source`` into a square ``(out_size, out_size)`` uint8 image.

    Args:
        source: decoded pixels and their full-image affine.
        image_to_out: ``(2, 3)`` float64 affine from full-image pixels to output pixels.
    Pixels outside the decoded array are 0. Bilinear interpolation.

    OpenCV is given the output → source map itself, rounded to 1/1024 px: its coordinate
    arithmetic is then exact, so a source holding only a region of a decode (an integer
    ``origin``) gives the pixels the whole decode gives.
    """
    out_to_image = invert_affine_np(image_to_out.numpy())
    M = compose_affine_np(source.from_image.numpy(), out_to_image)  # out → decode grid
    M = np.round(M * _MAP_GRID) / _MAP_GRID
    M[:, 2] -= source.origin  # exact: integers off numbers on a 1/1024 grid
    return cv2.warpAffine(
        source.pixels, M, (out_size, out_size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT, borderValue=0,
    )  # fmt: skip


def mask_target(
    mask: ImageSource, image_to_input: Tensor, in_size: int, out_size: int
) -> np.ndarray:
    """The ``(out_size, out_size)`` float32 {0, 1} mask target of a view.

    The mask is warped with the view's image affine to the input size, then area-averaged
    down to ``out_size`` and binarised at half coverage (a plain warp to the small size
    would point-sample and alias). Same pixel map as warping straight to ``out_size``.
    """
    fine = warp(mask, image_to_input, in_size)
    coarse = cv2.resize(fine, (out_size, out_size), interpolation=cv2.INTER_AREA)
    return (coarse >= MASK_THRESHOLD).astype(np.float32)
