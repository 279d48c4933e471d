"""Square crops around the target and the affine that resamples them (docs/conventions.md §4).

A crop is ``(..., 3)`` = ``(crop_cx, crop_cy, s)`` in full-image pixels: a square of
side ``s`` centred on ``(crop_cx, crop_cy)``. Its input image of ``out_size`` pixels
maps the continuous crop square ``[c − s/2, c + s/2]`` onto ``[−0.5, out_size − 0.5]``
(pixel-centre convention on both sides).

The ``*_np`` twins do the same arithmetic on one crop or affine in numpy float64: the
data workers compute a few per view, where a dozen tiny torch operations cost more
than the rest of the affine work.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor


def box_from_points(uv: Tensor, image_size: tuple[int, int] | None = None) -> Tensor:
    """Axis-aligned box ``(..., 4)`` = ``(x1, y1, x2, y2)`` around pixels ``(..., N, 2)``.

    With ``image_size`` = (width, height) the box is clipped to the image
    ``[-0.5, W - 0.5] × [-0.5, H - 0.5]``.
    """
    lo = uv.amin(dim=-2)
    hi = uv.amax(dim=-2)
    box = torch.cat((lo, hi), dim=-1)
    if image_size is not None:
        w, h = image_size
        limits_lo = torch.tensor([-0.5, -0.5, -0.5, -0.5], dtype=uv.dtype, device=uv.device)
        limits_hi = torch.tensor(
            [w - 0.5, h - 0.5, w - 0.5, h - 0.5], dtype=uv.dtype, device=uv.device
        )
        box = torch.minimum(torch.maximum(box, limits_lo), limits_hi)
    return box


def box_iou(box_a: Tensor, box_b: Tensor) -> Tensor:
    """Intersection over union ``(...)`` of boxes ``(..., 4)`` = ``(x1, y1, x2, y2)``.

    Continuous pixel extents (no +1): a box ``(x1, y1, x2, y2)`` covers
    ``[x1, x2] × [y1, y2]``. Degenerate or disjoint boxes give 0; the inputs broadcast.
    """
    lo = torch.maximum(box_a[..., :2], box_b[..., :2])
    hi = torch.minimum(box_a[..., 2:], box_b[..., 2:])
    inter = (hi - lo).clamp_min(0).prod(dim=-1)
    area_a = (box_a[..., 2:] - box_a[..., :2]).clamp_min(0).prod(dim=-1)
    area_b = (box_b[..., 2:] - box_b[..., :2]).clamp_min(0).prod(dim=-1)
    union = area_a + area_b - inter
    return torch.where(union > 0, inter / union.clamp_min(torch.finfo(union.dtype).tiny), 0.0)


def crop_from_box(box: Tensor, pad: float | Tensor = 1.2) -> Tensor:
    """Square crop ``(..., 3)`` centred on the box ``(..., 4)``, side ``pad · max(w, h)``."""
    x1, y1, x2, y2 = box.unbind(-1)
    side = torch.maximum(x2 - x1, y2 - y1) * pad
    return torch.stack((0.5 * (x1 + x2), 0.5 * (y1 + y2), side), dim=-1)


def crop_to_input_affine(crop: Tensor, out_size: int) -> Tensor:
    """Affine ``(..., 2, 3)`` from full-image pixels to crop-input pixels.

    ``x_in = (u − c_x + s/2) · out/s − 0.5`` (and likewise for v).
    """
    cx, cy, s = crop.unbind(-1)
    scale = out_size / s
    zero = torch.zeros_like(scale)
    row0 = torch.stack((scale, zero, (s / 2 - cx) * scale - 0.5), dim=-1)
    row1 = torch.stack((zero, scale, (s / 2 - cy) * scale - 0.5), dim=-1)
    return torch.stack((row0, row1), dim=-2)


def resize_affine(scale: Tensor) -> Tensor:
    """Affine ``(..., 2, 3)`` from an image's pixels to the image resized by ``scale`` ``(...)``.

    Pixel-centre convention: ``u' = (u + 0.5) · scale − 0.5``. ``scale = 1/r`` is the
    pixel map of OpenCV's ``IMREAD_REDUCED_*_r`` decoding and of ``cv2.resize(INTER_AREA)``.
    """
    zero = torch.zeros_like(scale)
    off = 0.5 * scale - 0.5
    row0 = torch.stack((scale, zero, off), dim=-1)
    row1 = torch.stack((zero, scale, off), dim=-1)
    return torch.stack((row0, row1), dim=-2)


def apply_affine(A: Tensor, uv: Tensor) -> Tensor:
    """Apply affines ``(..., 2, 3)`` to points ``(..., 2)``."""
    return (A[..., :2] @ uv.unsqueeze(-1)).squeeze(-1) + A[..., 2]


def compose_affine(A_second: Tensor, A_first: Tensor) -> Tensor:
    """The affine ``(..., 2, 3)`` of applying ``A_first`` then ``A_second``."""
    lin = A_second[..., :2] @ A_first[..., :2]
    off = (A_second[..., :2] @ A_first[..., 2:]).squeeze(-1) + A_second[..., 2]
    return torch.cat((lin, off.unsqueeze(-1)), dim=-1)


def invert_affine(A: Tensor) -> Tensor:
    """Inverse ``(..., 2, 3)`` of the affines ``(..., 2, 3)``."""
    lin_inv = torch.linalg.inv(A[..., :2])
    off = -(lin_inv @ A[..., 2:]).squeeze(-1)
    return torch.cat((lin_inv, off.unsqueeze(-1)), dim=-1)


def crop_to_input_affine_np(crop: np.ndarray, out_size: int) -> np.ndarray:
    """:func:`crop_to_input_affine` of one crop ``(3,)``: ``(2, 3)`` float64 numpy."""
    cx, cy, s = (float(v) for v in crop)
    k = (1.0 / s) * out_size  # as torch computes ``out_size / s``: bit-identical
    return np.array([[k, 0.0, (s / 2 - cx) * k - 0.5], [0.0, k, (s / 2 - cy) * k - 0.5]])


def compose_affine_np(A_second: np.ndarray, A_first: np.ndarray) -> np.ndarray:
    """:func:`compose_affine` of two ``(2, 3)`` numpy affines."""
    lin = A_second[:, :2]
    return np.concatenate(
        (lin @ A_first[:, :2], (lin @ A_first[:, 2] + A_second[:, 2])[:, None]), 1
    )


def invert_linear_np(M: np.ndarray) -> np.ndarray:
    """Inverse ``(2, 2)`` of a ``(2, 2)`` numpy matrix, in closed form without LAPACK
    (adjugate over determinant; a diagonal one as ``1/a`` on the diagonal): a few µs where
    ``np.linalg.inv`` takes tens for one small matrix. Raises ``np.linalg.LinAlgError``
    for a singular one."""
    (a, b), (c, d) = M.tolist()
    if b == 0.0 and c == 0.0:
        if a == 0.0 or d == 0.0:
            raise np.linalg.LinAlgError("singular 2x2 matrix")
        return np.array([[1.0 / a, 0.0], [0.0, 1.0 / d]])
    det = a * d - b * c
    if det == 0.0:
        raise np.linalg.LinAlgError("singular 2x2 matrix")
    return np.array([[d / det, -b / det], [-c / det, a / det]])


def invert_affine_np(A: np.ndarray) -> np.ndarray:
    """:func:`invert_affine` of one ``(2, 3)`` numpy affine."""
    lin_inv = invert_linear_np(A[:, :2])
    return np.concatenate((lin_inv, -(lin_inv @ A[:, 2])[:, None]), 1)
