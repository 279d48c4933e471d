"""Where each view's crop is: target box, training jitter, wide crops, the SE(2) view.

Conventions: docs/conventions.md §4.

All geometry comes from :mod:`paidvit.geometry`; this module only decides the crops.
Everything is float64, for one sample: torch tensors in and out, the per-view affine
arithmetic in numpy (the ``*_np`` twins of :mod:`paidvit.geometry.crops`).

* The target **outline** is the convex hull of the mask's foreground pixel centres
  (``half_pixel = 0.5``: the box reaches the pixel edges), or else the 11 Tango
  keypoints and the body origin projected with distortion and clamped to the image.
* The **box** of a view is the bounding box of the outline in that view's frame
  (clipped to the image for the unrotated view).
* **Jitter** (training): the crop side is ``pad · b`` with ``pad ~ U(train_pad_min,
  train_pad_max)``, ``b`` the box's longer side, and its centre moves by
  ``U(−jitter_shift, jitter_shift) · b`` on each axis. At test time ``pad = data.pad``.
* A **loose** crop (probability ``loose_crop_prob``) draws its pad log-uniformly in
  ``[train_pad_max, loose_pad_max]`` and its shift in ``± loose_shift · b``: the wide,
  off-centre crops around a first-pass box that the detector-free refinement starts from.
* A **wide** crop (probability ``wide_crop_prob``) covers the whole image: centred on
  the image centre (``((W − 1)/2, (H − 1)/2)``, mapped into the view's frame), side
  ``max(W, H)``.
* The **rotated** view turns the full image by θ about the principal point
  (:func:`~paidvit.geometry.se2_image_affine`), its labels are
  :func:`~paidvit.geometry.se2_rotate_pose`, and its crop is taken around the box of
  the rotated outline with the same pad and shift fractions as the plain view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from ..config import DataConfig
from ..constants import MAX_FIELD_TAN, TANGO_KEYPOINTS_M
from ..geometry import (
    apply_affine,
    compose_affine_np,
    crop_to_input_affine,
    crop_to_input_affine_np,
    project_points,
)
from .speedplus import Camera

BODY_POINTS_M = torch.tensor((*TANGO_KEYPOINTS_M, (0.0, 0.0, 0.0)), dtype=torch.float64)
"""``(12, 3)`` float64 the 11 Tango keypoints and the body origin (body frame, metres):
the points whose box bounds the target without a mask."""
KEYPOINTS_M = BODY_POINTS_M[:-1]
"""``(11, 3)`` float64 the Tango keypoints (body frame, metres)."""
_IDENTITY = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], dtype=torch.float64)
_IDENTITY_NP = _IDENTITY.numpy()


@dataclass(frozen=True)
class Outline:
    """Points ``(N, 2)`` float64 in full-image pixels that bound the target."""

    points: Tensor
    half_pixel: float
    from_mask: bool


@dataclass(frozen=True)
class Jitter:
    """One sample's random crop choices (all neutral at test time)."""

    pad: float
    shift: tuple[float, float]
    wide: bool
    theta_rad: float


@dataclass(frozen=True)
class ViewGeometry:
    """One view's crop, frame and label pose.

    Attributes:
        crop: ``(3,)`` ``(crop_cx, crop_cy, s)`` in the view's full-image pixels.
        image_to_view: ``(2, 3)`` full-image → view-frame pixels (identity or SE(2)).
        R_cam_obj: ``(3, 3)`` and t_cam_obj: ``(3,)`` metres, the view's label pose.
        box: ``(4,)`` the target box in the view frame.
        theta_rad: the in-plane angle of the view (0 for the plain view).
    The affines below are computed once per input size (a sample's views reuse them).
    """

    crop: Tensor
    image_to_view: Tensor
    R_cam_obj: Tensor
    t_cam_obj: Tensor
    box: Tensor
    theta_rad: float = 0.0
    _memo: dict = field(default_factory=dict, compare=False, repr=False)

    def _crop_to_input(self, out_size: int) -> np.ndarray:
        key = ("crop_to_input", out_size)
        if key not in self._memo:
            self._memo[key] = crop_to_input_affine_np(self.crop.numpy(), out_size)
        return self._memo[key]

    def image_to_input(self, out_size: int) -> Tensor:
        """``(2, 3)`` affine from full-image pixels to this view's input pixels."""
        key = ("image_to_input", out_size)
        if key not in self._memo:
            A = self._crop_to_input(out_size)
            if self.image_to_view is not _IDENTITY:  # (composing with it changes nothing)
                A = compose_affine_np(A, self.image_to_view.numpy())
            self._memo[key] = torch.from_numpy(A)
        return self._memo[key]

    def box_in_input(self, out_size: int) -> tuple[float, float, float, float]:
        """The target box ``(x1, y1, x2, y2)`` in this view's input pixels."""
        key = ("box_in_input", out_size)
        if key not in self._memo:
            (k, _, bx), (_, _, by) = self._crop_to_input(out_size).tolist()  # scale, shift
            x1, y1, x2, y2 = self.box.tolist()
            self._memo[key] = (x1 * k + bx, y1 * k + by, x2 * k + bx, y2 * k + by)
        return self._memo[key]


def points_in_input(
    points_obj: Tensor,
    R_cam_obj: Tensor,
    t_cam_obj: Tensor,
    K: Tensor,
    dist: Tensor,
    crop: Tensor,
    out_size: int,
) -> Tensor:
    """Body-frame points ``(N, 3)`` seen with poses ``(..., 3, 3)``, ``(..., 3)`` through
    ``K (..., 3, 3)``, ``dist (..., 5)`` → input pixels ``(..., N, 2)`` of ``crop (..., 3)``."""
    x_cam = points_obj @ R_cam_obj.transpose(-1, -2) + t_cam_obj[..., None, :]  # (..., N, 3)
    uv = project_points(x_cam, K[..., None, :, :], dist[..., None, :])
    return apply_affine(crop_to_input_affine(crop, out_size)[..., None, :, :], uv)


def keypoint_outline(R_cam_obj: Tensor, t_cam_obj: Tensor, camera: Camera) -> Outline:
    """The 11 Tango keypoints and the body origin projected (with distortion), clamped to
    the image. Points more than :data:`MAX_FIELD_TAN` off axis are first pulled back to
    it along their direction, so that they land on the right image border."""
    x_cam = BODY_POINTS_M @ R_cam_obj.T + t_cam_obj  # (12, 3), z > 0
    tan = x_cam[:, :2].norm(dim=-1) / x_cam[:, 2]
    shrink = (MAX_FIELD_TAN / tan.clamp_min(1e-12)).clamp(max=1.0)
    x_cam = torch.cat((x_cam[:, :2] * shrink[:, None], x_cam[:, 2:]), dim=-1)
    uv = project_points(x_cam, camera.K, camera.dist)  # (12, 2)
    w, h = camera.image_size
    lo = torch.tensor([-0.5, -0.5], dtype=uv.dtype)
    hi = torch.tensor([w - 0.5, h - 0.5], dtype=uv.dtype)
    return Outline(torch.minimum(torch.maximum(uv, lo), hi), 0.0, from_mask=False)


def mask_outline_points(hull: np.ndarray) -> Outline:
    """An outline from :func:`paidvit.data.images.mask_outline`'s hull ``(N, 2)``."""
    return Outline(torch.from_numpy(hull), 0.5, from_mask=True)


def outline_box(outline: Outline, image_to_view: Tensor, theta_rad: float) -> Tensor:
    """Box ``(4,)`` of the outline in a view frame; a mask pixel's square turned by θ
    reaches ``½(|cos θ| + |sin θ|)`` beyond its centre."""
    A, pts = image_to_view.numpy(), outline.points.numpy()
    if theta_rad != 0.0 or not np.array_equal(A, _IDENTITY_NP):
        pts = pts @ A[:, :2].T + A[:, 2]
    margin = outline.half_pixel * (abs(math.cos(theta_rad)) + abs(math.sin(theta_rad)))
    return torch.from_numpy(np.concatenate((pts.min(0) - margin, pts.max(0) + margin)))


def draw_jitter(rng: np.random.Generator, cfg: DataConfig, train: bool) -> Jitter:
    """The crop choices of one sample. Every number is drawn even when unused, so turning
    one option on or off leaves the others' draws unchanged."""
    wide = rng.uniform() < cfg.wide_crop_prob
    pad = rng.uniform(cfg.train_pad_min, cfg.train_pad_max)
    shift = rng.uniform(-cfg.jitter_shift, cfg.jitter_shift, size=2)
    theta = math.radians(rng.uniform(-cfg.se2_max_deg, cfg.se2_max_deg))
    if not train:
        return Jitter(cfg.pad, (0.0, 0.0), False, 0.0)
    if cfg.loose_crop_prob > 0.0:  # drawn last: the draws above stay as they were without
        loose = rng.uniform() < cfg.loose_crop_prob
        loose_pad = math.exp(rng.uniform(math.log(cfg.train_pad_max), math.log(cfg.loose_pad_max)))
        loose_shift = rng.uniform(-cfg.loose_shift, cfg.loose_shift, size=2)
        if loose:
            pad, shift = loose_pad, loose_shift
    return Jitter(float(pad), (float(shift[0]), float(shift[1])), bool(wide), theta)


def _crop(box: Tensor, jitter: Jitter, wide_centre: np.ndarray, wide_side: float) -> Tensor:
    """:func:`~paidvit.geometry.crop_from_box` with the jitter's pad, moved by its shift
    (numpy, one crop: the arithmetic of the torch function)."""
    if jitter.wide:
        return torch.tensor((*wide_centre.tolist(), wide_side), dtype=torch.float64)
    x1, y1, x2, y2 = box.tolist()
    side = max(x2 - x1, y2 - y1)
    cx = 0.5 * (x1 + x2) + jitter.shift[0] * side
    cy = 0.5 * (y1 + y2) + jitter.shift[1] * side
    return torch.tensor((cx, cy, side * jitter.pad), dtype=torch.float64)


def view_geometry(
    R_cam_obj: Tensor,
    t_cam_obj: Tensor,
    outline: Outline,
    jitter: Jitter,
    camera: Camera,
    rotated: bool,
) -> ViewGeometry:
    """The plain view (``rotated=False``) or the SE(2) view (θ = ``jitter.theta_rad``)."""
    w, h = camera.image_size
    centre = np.array([(w - 1) / 2, (h - 1) / 2])
    if not rotated:
        pts = outline.points.numpy()
        x1, y1 = (pts.min(0) - outline.half_pixel).tolist()
        x2, y2 = (pts.max(0) + outline.half_pixel).tolist()
        limits = (w - 0.5, h - 0.5, w - 0.5, h - 0.5)  # box_from_points' clip
        clipped = [min(max(v, -0.5), lim) for v, lim in zip((x1, y1, x2, y2), limits, strict=True)]
        box = torch.tensor(clipped, dtype=torch.float64)
        crop = _crop(box, jitter, centre, float(max(w, h)))
        return ViewGeometry(crop, _IDENTITY, R_cam_obj, t_cam_obj, box, 0.0)
    A_np, R, t = _se2_np(camera.K.numpy(), R_cam_obj.numpy(), t_cam_obj.numpy(), jitter.theta_rad)
    A = torch.from_numpy(A_np)
    box = outline_box(outline, A, jitter.theta_rad)
    crop = _crop(box, jitter, A_np[:, :2] @ centre + A_np[:, 2], float(max(w, h)))
    return ViewGeometry(crop, A, torch.from_numpy(R), torch.from_numpy(t), box, jitter.theta_rad)


def _se2_np(
    K: np.ndarray, R_cam_obj: np.ndarray, t_cam_obj: np.ndarray, theta_rad: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`~paidvit.geometry.se2_image_affine` ``(2, 3)`` and
    :func:`~paidvit.geometry.se2_rotate_pose` ``(3, 3), (3,)`` of one view in numpy
    float64 (the same products; a dozen float64 torch operations of a few µs each
    otherwise)."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    key = K.tobytes()
    if key not in _K_INVERSE:
        _K_INVERSE[key] = np.linalg.inv(K)
    A = (K @ Rz @ _K_INVERSE[key])[:2]
    return A, Rz @ R_cam_obj, Rz @ t_cam_obj


_K_INVERSE: dict[bytes, np.ndarray] = {}
"""``K⁻¹`` of each camera seen (one, in practice)."""
