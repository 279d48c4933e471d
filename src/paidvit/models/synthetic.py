"""Synthetic :class:`~paidvit.data.batch.PoseBatch` es: random crops with exact targets.

For smoke tests and benchmarks of the model and the objective without any dataset:
random poses in front of the SPEED+ camera, crops around the projected Tango keypoints,
targets from :func:`paidvit.geometry.encode_pose` (so every (crop, target) pair is
exact), images, masks and illumination targets of random noise. The weak view shares
the plain view's crop and labels; the rotated view carries ``Rz(θ)``-rotated labels.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS, TANGO_KEYPOINTS_M
from ..data.batch import PoseBatch, PoseView
from ..geometry import (
    RotationTarget,
    box_from_points,
    crop_from_box,
    encode_pose,
    project_points,
    quat_to_rotmat,
    se2_rotate_pose,
)


def random_pose(B: int, generator: torch.Generator) -> tuple[Tensor, Tensor]:
    """``(R_cam_obj (B, 3, 3), t_cam_obj (B, 3))`` float64: uniform rotations, 4–12 m deep."""
    R = quat_to_rotmat(torch.randn(B, 4, generator=generator, dtype=torch.float64))
    z = 4 + 8 * torch.rand(B, generator=generator, dtype=torch.float64)
    xy = (torch.rand(B, 2, generator=generator, dtype=torch.float64) - 0.5) * 0.4 * z[:, None]
    return R, torch.cat((xy, z[:, None]), dim=-1)


def synthetic_view(
    R_cam_obj: Tensor,
    t_cam_obj: Tensor,
    *,
    img_size: int,
    mask_size: int,
    num_illum: int,
    generator: torch.Generator,
    rotation_target: RotationTarget = "apparent",
    depth_ref_m: float = 1.0,
) -> PoseView:
    """A float32 :class:`PoseView` of poses ``(B, 3, 3)``, ``(B, 3)``: SPEED+ camera, the
    keypoint-box crop (pad 1.2), exact ``U``/``r6d`` targets, noise images and masks."""
    B = R_cam_obj.shape[0]
    K = torch.tensor(SPEEDPLUS_CAMERA_MATRIX, dtype=torch.float64).expand(B, 3, 3)
    dist = torch.tensor(SPEEDPLUS_DIST_COEFFS, dtype=torch.float64).expand(B, 5)
    kpts = torch.tensor(TANGO_KEYPOINTS_M, dtype=torch.float64)
    x_cam = kpts @ R_cam_obj.transpose(-1, -2) + t_cam_obj[:, None]  # (B, 11, 3)
    crop = crop_from_box(box_from_points(project_points(x_cam, K[:, None], dist[:, None])), 1.2)
    U, r6d = encode_pose(R_cam_obj, t_cam_obj, K, dist, crop, depth_ref_m, rotation_target)
    f32 = torch.float32
    mask = torch.rand(B, 1, mask_size, mask_size, generator=generator) > 0.5
    return PoseView(
        image=torch.randn(B, 3, img_size, img_size, generator=generator),
        crop=crop.to(f32), K=K.to(f32).contiguous(), dist=dist.to(f32).contiguous(),
        R_cam_obj=R_cam_obj.to(f32), t_cam_obj=t_cam_obj.to(f32), U=U.to(f32), r6d=r6d.to(f32),
        mask=mask.to(f32), has_mask=torch.ones(B, dtype=torch.bool),
        illum=torch.rand(B, num_illum, generator=generator),
    )  # fmt: skip


def synthetic_batch(
    B: int,
    *,
    img_size: int,
    mask_size: int,
    num_illum: int,
    seed: int = 0,
    weak: bool = True,
    rotated: bool = True,
    rotation_target: RotationTarget = "apparent",
    depth_ref_m: float = 1.0,
) -> PoseBatch:
    """A :class:`PoseBatch` of ``B`` samples: the plain view, and optionally the weak
    view (same crop and labels, other pixels) and the view rotated by θ ~ U(−1, 1) rad."""
    g = torch.Generator().manual_seed(seed)
    kw = dict(img_size=img_size, mask_size=mask_size, num_illum=num_illum, generator=g,
              rotation_target=rotation_target, depth_ref_m=depth_ref_m)  # fmt: skip
    R, t = random_pose(B, g)
    plain = synthetic_view(R, t, **kw)
    weak_view = rotated_view = theta = None
    if weak:
        weak_view = synthetic_view(R, t, **kw)
        weak_view.crop, weak_view.U, weak_view.r6d = plain.crop, plain.U, plain.r6d
        weak_view.mask = plain.mask
    if rotated:
        theta = 2.0 * torch.rand(B, generator=g, dtype=torch.float64) - 1.0
        rotated_view = synthetic_view(*se2_rotate_pose(R, t, theta), **kw)
    return PoseBatch(
        plain=plain,
        weak=weak_view,
        rotated=rotated_view,
        theta_rad=None if theta is None else theta.float(),
        index=torch.arange(B),
        filenames=[f"synthetic{i:06d}.jpg" for i in range(B)],
    )
