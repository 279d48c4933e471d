"""Overlay pictures: the predicted pose drawn on the image it came from.

The Tango wireframe (``paidvit.constants.TANGO_WIREFRAME_EDGES``) and the body axes are
sampled along each segment in the body frame and every sample is projected through the
camera with its lens distortion (:func:`paidvit.geometry.project_points`), so the lines
bend exactly as the image does. Colours (BGR): body x red, y green, z blue, wireframe
cyan, antenna tips magenta, the box yellow.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from ..constants import TANGO_KEYPOINTS_M, TANGO_WIREFRAME_EDGES
from ..geometry import project_points

AXIS_LENGTH_M = 0.5
"""Length of the drawn body axes, metres."""
_SAMPLES = 16
_ANTENNA_TIPS = (8, 9, 10)
_AXIS_COLOURS = ((0, 0, 255), (0, 255, 0), (255, 0, 0))


def _segments_to_pixels(
    starts: Tensor, ends: Tensor, R: Tensor, t: Tensor, K: Tensor, dist: Tensor | None
) -> np.ndarray:
    """Body-frame segments ``(E, 3)`` → sampled distorted pixels ``(E, _SAMPLES, 2)``."""
    s = torch.linspace(0.0, 1.0, _SAMPLES, dtype=R.dtype)[None, :, None]  # (1, S, 1)
    pts = starts[:, None] + s * (ends - starts)[:, None]  # (E, S, 3) body frame
    x_cam = pts @ R.T + t  # (E, S, 3) camera frame
    return project_points(x_cam, K, dist).numpy()


def draw_pose_overlay(
    gray: np.ndarray,
    R_cam_obj: np.ndarray | Tensor,
    t_cam_obj: np.ndarray | Tensor,
    K: np.ndarray | Tensor,
    dist: np.ndarray | Tensor | None = None,
    box: np.ndarray | Tensor | None = None,
) -> np.ndarray:
    """Draw a pose on a grey image.

    Args:
        gray: ``(H, W)`` float in ``[0, 1]`` (or uint8).
        R_cam_obj: ``(3, 3)``; t_cam_obj: ``(3,)`` metres.
        K: ``(3, 3)``; dist: ``(5,)`` OpenCV distortion or None.
        box: ``(4,)`` ``(x1, y1, x2, y2)`` pixels to outline, or None.
    Returns:
        ``(H, W, 3)`` uint8 BGR picture (for ``cv2.imwrite``).
    """
    import cv2

    def f64(x):
        return None if x is None else torch.as_tensor(np.asarray(x), dtype=torch.float64)

    R, t, K_, dist_ = f64(R_cam_obj), f64(t_cam_obj), f64(K), f64(dist)
    base = gray if gray.dtype == np.uint8 else (np.clip(gray, 0, 1) * 255 + 0.5).astype(np.uint8)
    canvas = cv2.cvtColor(base, cv2.COLOR_GRAY2BGR)
    h, w = base.shape
    thick = max(1, round(min(h, w) / 400))
    if box is not None:
        x1, y1, x2, y2 = (round(float(v)) for v in np.asarray(box))
        cv2.rectangle(canvas, (x1, y1), (x2, y2), (0, 255, 255), thick, cv2.LINE_AA)
    if float(t[2]) <= 0:
        return canvas  # behind the camera: nothing sensible to project
    kp = torch.tensor(TANGO_KEYPOINTS_M, dtype=torch.float64)  # (11, 3)
    edges = torch.tensor(TANGO_WIREFRAME_EDGES)  # (E, 2)
    wire = _segments_to_pixels(kp[edges[:, 0]], kp[edges[:, 1]], R, t, K_, dist_)
    origin = torch.zeros(3, 3, dtype=torch.float64)
    axes = _segments_to_pixels(
        origin, AXIS_LENGTH_M * torch.eye(3, dtype=torch.float64), R, t, K_, dist_
    )
    shift = 4  # sub-pixel drawing: coordinates in 1/16 px
    polys = [np.round(p * (1 << shift)).astype(np.int32) for p in wire]
    cv2.polylines(canvas, polys, False, (255, 255, 0), thick, cv2.LINE_AA, shift)
    for pts, colour in zip(axes, _AXIS_COLOURS, strict=True):
        poly = np.round(pts * (1 << shift)).astype(np.int32)
        cv2.polylines(canvas, [poly], False, colour, thick + 1, cv2.LINE_AA, shift)
    tips = project_points(kp[list(_ANTENNA_TIPS)] @ R.T + t, K_, dist_).numpy()
    for u, v in tips:
        cv2.circle(canvas, (round(u), round(v)), 2 * thick + 1, (255, 0, 255), thick, cv2.LINE_AA)
    return canvas
