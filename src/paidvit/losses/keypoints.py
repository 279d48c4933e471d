"""Projected Tango keypoints and their crop-normalised disagreement (shared by L_ppc and L_se2)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from ..constants import TANGO_KEYPOINTS_M
from ..geometry import project_points

MIN_DEPTH_M = 0.05
"""Keypoints of a wildly wrong predicted pose are kept at least this far in front of the
camera before projection, so early-training predictions cannot divide by ~0."""


def project_keypoints(
    R_cam_obj: Tensor, t_cam_obj: Tensor, K: Tensor, dist: Tensor | None
) -> Tensor:
    """The 11 Tango keypoints seen with pose ``(R (B, 3, 3), t (B, 3))`` → pixels ``(B, 11, 2)``.

    Distorted projection through :func:`paidvit.geometry.project_points`
    (``K (B, 3, 3)``, ``dist (B, 5)`` or None); depths are floored at :data:`MIN_DEPTH_M`.
    """
    kpts = torch.tensor(TANGO_KEYPOINTS_M, dtype=R_cam_obj.dtype, device=R_cam_obj.device)
    x_cam = kpts @ R_cam_obj.transpose(-1, -2) + t_cam_obj[:, None]  # (B, 11, 3)
    x_cam = torch.cat((x_cam[..., :2], x_cam[..., 2:].clamp_min(MIN_DEPTH_M)), dim=-1)
    return project_points(x_cam, K[:, None], None if dist is None else dist[:, None])


def keypoint_spread(uv: Tensor) -> Tensor:
    """``(B,)`` RMS distance in pixels of the keypoints ``uv (B, N, 2)`` from their centroid."""
    centred = uv - uv.mean(dim=1, keepdim=True)
    return centred.square().sum(dim=-1).mean(dim=1).sqrt().clamp_min(1e-6)


def consistency_scale(uv_teacher: Tensor, crop_side: Tensor, scale: str) -> Tensor:
    """The ``(B,)`` pixel unit of L_ppc / L_se2: the crop side (``"crop"``, the paper's)
    or the teacher's own keypoint spread (``"teacher"``, detached): then moving the target
    farther away, which shrinks both projections, no longer lowers the disagreement."""
    if scale == "teacher":
        return keypoint_spread(uv_teacher.detach())
    return crop_side


def keypoint_disagreement(
    uv_student: Tensor, uv_teacher: Tensor, crop_side: Tensor, beta: float
) -> Tensor:
    """Mean Smooth-L1 of ``(uv_student − uv_teacher) / s`` over batch, 11 keypoints and u, v.

    ``uv_*`` ``(B, 11, 2)`` pixels, ``crop_side`` ``(B,)`` pixels; the teacher is detached
    here (stop-gradient); ``beta`` in crop sides.
    """
    s = crop_side[:, None, None]
    return F.smooth_l1_loss(uv_student / s, uv_teacher.detach() / s, beta=beta)


def pose_consistency(
    R_student: Tensor, t_student: Tensor, R_teacher: Tensor, t_teacher: Tensor,
    K: Tensor, dist: Tensor | None, crop_side: Tensor, beta: float, scale: str, split: bool,
) -> Tensor:  # fmt: skip
    """Keypoint disagreement of a student pose with a (detached) teacher pose, both
    ``R (B, 3, 3)``, ``t (B, 3)`` in the same camera ``K``, ``dist``; unit
    :func:`consistency_scale` of the teacher's projection and ``crop_side (B,)``.

    ``split=False``: the keypoints projected with the student's whole pose (L_ppc and
    L_se2 as the paper defines them). ``split=True``: the mean of two disagreements, the
    student's rotation at the teacher's translation and the teacher's rotation at the
    student's translation, so that a rotation the student gets wrong can no longer be
    half-hidden by predicting the target farther away (smaller projections), which the
    joint form rewards when no supervised term holds the depth.
    """
    R_teacher, t_teacher = R_teacher.detach(), t_teacher.detach()
    uv_teacher = project_keypoints(R_teacher, t_teacher, K, dist)
    unit = consistency_scale(uv_teacher, crop_side, scale)
    if not split:
        uv = project_keypoints(R_student, t_student, K, dist)
        return keypoint_disagreement(uv, uv_teacher, unit, beta)
    uv_rotation = project_keypoints(R_student, t_teacher, K, dist)
    uv_translation = project_keypoints(R_teacher, t_student, K, dist)
    return 0.5 * (
        keypoint_disagreement(uv_rotation, uv_teacher, unit, beta)
        + keypoint_disagreement(uv_translation, uv_teacher, unit, beta)
    )
