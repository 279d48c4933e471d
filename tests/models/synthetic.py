"""Synthetic :class:`PoseBatch` es for model and loss tests: random images, exact targets.

The targets are built with :mod:`paidvit.geometry` from random poses in front of the
SPEED+ camera, so (crop, target) pairs are exact; images are noise (the tests check
shapes, gradients and the objective's bookkeeping, not what the network learns).
"""

from __future__ import annotations

import torch
from torch import Tensor

from paidvit.config import Config, load_config
from paidvit.constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS, TANGO_KEYPOINTS_M
from paidvit.data.batch import PoseBatch, PoseView
from paidvit.geometry import (
    box_from_points,
    crop_from_box,
    encode_pose,
    project_points,
    quat_to_rotmat,
    se2_rotate_pose,
)

TINY_OVERRIDES = (
    "model.backbone.name=vit_tiny_patch16_224",
    "model.backbone.img_size=32",
    "model.backbone.drop_path_rate=0.0",
    "model.pose_head.hidden_dim=32",
    "model.pose_head.blocks=1",
    "model.mask_channels=16",
)
"""Make any config CPU-tiny: ViT-Ti/16 at 32×32 (a 2×2 grid), small heads."""
NUM_ILLUM = 5


def tiny_config(path: str | None = "configs/g3.yaml", *extra: str) -> Config:
    return load_config(path, [*TINY_OVERRIDES, *extra])


def random_pose(B: int, generator: torch.Generator) -> tuple[Tensor, Tensor]:
    """``(R_cam_obj (B, 3, 3), t_cam_obj (B, 3))`` random rotations, 4–12 m, near the axis."""
    R = quat_to_rotmat(torch.randn(B, 4, generator=generator, dtype=torch.float64))
    z = 4 + 8 * torch.rand(B, generator=generator, dtype=torch.float64)
    xy = (torch.rand(B, 2, generator=generator, dtype=torch.float64) - 0.5) * 0.4 * z[:, None]
    return R, torch.cat((xy, z[:, None]), dim=-1)


def make_view(
    R: Tensor, t: Tensor, img_size: int, mask_size: int, generator: torch.Generator,
    rotation_target: str = "apparent", depth_ref_m: float = 1.0,
) -> PoseView:  # fmt: skip
    """A view of poses ``(R, t)`` with the SPEED+ camera, the keypoint box crop and noise images."""
    B = R.shape[0]
    K = torch.tensor(SPEEDPLUS_CAMERA_MATRIX, dtype=torch.float64).expand(B, 3, 3)
    dist = torch.tensor(SPEEDPLUS_DIST_COEFFS, dtype=torch.float64).expand(B, 5)
    kpts = torch.tensor(TANGO_KEYPOINTS_M, dtype=torch.float64)
    uv = project_points(kpts @ R.transpose(-1, -2) + t[:, None], K[:, None], dist[:, None])
    crop = crop_from_box(box_from_points(uv), 1.2)
    U, r6d = encode_pose(R, t, K, dist, crop, depth_ref_m, rotation_target)  # type: ignore[arg-type]
    f32 = torch.float32
    return PoseView(
        image=torch.randn(B, 3, img_size, img_size, generator=generator),
        crop=crop.to(f32), K=K.to(f32).contiguous(), dist=dist.to(f32).contiguous(),
        R_cam_obj=R.to(f32), t_cam_obj=t.to(f32), U=U.to(f32), r6d=r6d.to(f32),
        mask=(torch.rand(B, 1, mask_size, mask_size, generator=generator) > 0.5).to(f32),
        has_mask=torch.ones(B, dtype=torch.bool),
        illum=torch.rand(B, NUM_ILLUM, generator=generator),
    )  # fmt: skip


def make_batch(
    B: int, img_size: int, mask_size: int, seed: int = 0, strong: bool = True, rotated: bool = True
) -> PoseBatch:
    """A :class:`PoseBatch` with a plain view and optionally strong and rotated views."""
    g = torch.Generator().manual_seed(seed)
    R, t = random_pose(B, g)
    plain = make_view(R, t, img_size, mask_size, g)
    strong_view = theta = rotated_view = None
    if strong:
        strong_view = make_view(R, t, img_size, mask_size, g)
        strong_view.crop, strong_view.U, strong_view.r6d = plain.crop, plain.U, plain.r6d
    if rotated:
        theta = (torch.rand(B, generator=g, dtype=torch.float64) - 0.5) * 2.0
        rotated_view = make_view(*se2_rotate_pose(R, t, theta), img_size, mask_size, g)
        theta = theta.float()
    return PoseBatch(plain=plain, strong=strong_view, rotated=rotated_view, theta_rad=theta)
