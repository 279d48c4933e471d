"""The pinhole camera with OpenCV's 5-coefficient lens distortion (docs/conventions.md §2, §3).

Pixels: origin at the centre of the top-left pixel, u right, v down. Camera frame:
x right, y down, z along the optical axis. ``K`` ``(..., 3, 3)`` and ``dist``
``(..., 5)`` = ``(k1, k2, p1, p2, k3)`` broadcast against the leading dimensions of
the points, e.g. ``K[:, None]`` for points ``(B, N, 3)`` and ``K`` ``(B, 3, 3)``.
"""

from __future__ import annotations

import torch
from torch import Tensor

UNDISTORT_ITERATIONS = 20
"""Fixed-point iterations in :func:`undistort_points`; 20 reach float64 round-off for SPEED+."""


def _distort_normalized(xy: Tensor, dist: Tensor | None) -> Tensor:
    """Apply the OpenCV distortion to normalised image coordinates ``(..., 2)``."""
    if dist is None:
        return xy
    x, y = xy[..., 0], xy[..., 1]
    k1, k2, p1, p2, k3 = dist.unbind(-1)
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return torch.stack((xd, yd), dim=-1)


def normalized_to_pixels(xy: Tensor, K: Tensor) -> Tensor:
    """Normalised (already distorted) coordinates ``(..., 2)`` → pixels ``(..., 2)``."""
    x, y = xy[..., 0], xy[..., 1]
    u = K[..., 0, 0] * x + K[..., 0, 1] * y + K[..., 0, 2]
    v = K[..., 1, 1] * y + K[..., 1, 2]
    return torch.stack((u, v), dim=-1)


def pixels_to_normalized(uv: Tensor, K: Tensor) -> Tensor:
    """Pixels ``(..., 2)`` → normalised (still distorted) coordinates ``(..., 2)``."""
    y = (uv[..., 1] - K[..., 1, 2]) / K[..., 1, 1]
    x = (uv[..., 0] - K[..., 0, 2] - K[..., 0, 1] * y) / K[..., 0, 0]
    return torch.stack((x, y), dim=-1)


def project_points(x_cam: Tensor, K: Tensor, dist: Tensor | None = None) -> Tensor:
    """Project camera-frame points ``(..., 3)`` in metres to distorted pixels ``(..., 2)``.

    Equivalent to ``cv2.projectPoints`` with zero rvec/tvec. ``dist`` None means pinhole.
    Points must be in front of the camera (z > 0).
    """
    xy = x_cam[..., :2] / x_cam[..., 2:3]
    return normalized_to_pixels(_distort_normalized(xy, dist), K)


def undistort_points(
    uv: Tensor, K: Tensor, dist: Tensor | None = None, iterations: int = UNDISTORT_ITERATIONS
) -> Tensor:
    """Distorted pixels ``(..., 2)`` → undistorted normalised ray coordinates ``(..., 2)``.

    The fixed-point iteration of ``cv2.undistortPoints`` (unrolled, so differentiable
    and exportable): ``x ← (x_d − δ(x)) / radial(x)``. The ray of a pixel is
    ``(x_n, y_n, 1)``.
    """
    xy0 = pixels_to_normalized(uv, K)
    if dist is None:
        return xy0
    k1, k2, p1, p2, k3 = dist.unbind(-1)
    x0, y0 = xy0[..., 0], xy0[..., 1]
    x, y = x0, y0
    for _ in range(iterations):
        r2 = x * x + y * y
        inv_radial = 1 / (1 + r2 * (k1 + r2 * (k2 + r2 * k3)))
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x = (x0 - dx) * inv_radial
        y = (y0 - dy) * inv_radial
    return torch.stack((x, y), dim=-1)


def scale_intrinsics(K: Tensor, sx: float, sy: float) -> Tensor:
    """Intrinsics ``(..., 3, 3)`` of the same camera with the image resized by (sx, sy).

    With the pixel-centre convention a pixel centre ``u`` maps to ``(u + 0.5) s − 0.5``.
    """
    S = torch.tensor(
        [[sx, 0, 0.5 * sx - 0.5], [0, sy, 0.5 * sy - 0.5], [0, 0, 1]],
        dtype=K.dtype,
        device=K.device,
    )
    return S @ K
