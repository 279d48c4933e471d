"""In-plane rotation: exact label transform ↔ image affine."""

from __future__ import annotations

import math

import torch

from paidvit import geometry as g
from paidvit.constants import TANGO_KEYPOINTS_M

from .conftest import speedplus_camera


def _keypoints_cam(R, t):
    kp = torch.tensor(TANGO_KEYPOINTS_M, dtype=R.dtype)
    return torch.einsum("...ij,kj->...ki", R, kp) + t[..., None, :]


def _random_pose(seed: int):
    gen = torch.Generator().manual_seed(seed)
    R = g.quat_to_rotmat(torch.randn(8, 4, generator=gen, dtype=torch.float64))
    t = torch.randn(8, 3, generator=gen, dtype=torch.float64) * torch.tensor(
        [0.6, 0.4, 0.0], dtype=torch.float64
    )
    t[:, 2] = 4 + 6 * torch.rand(8, generator=gen, dtype=torch.float64)
    theta = (torch.rand(8, generator=gen, dtype=torch.float64) * 2 - 1) * math.pi
    return R, t, theta


def test_se2_affine_matches_rotated_pose_pinhole():
    K, _ = speedplus_camera()
    R, t, theta = _random_pose(0)
    R2, t2 = g.se2_rotate_pose(R, t, theta)
    uv = g.project_points(_keypoints_cam(R, t), K)
    uv_rot = g.project_points(_keypoints_cam(R2, t2), K)
    A = g.se2_image_affine(K, theta)
    assert (g.apply_affine(A[:, None], uv) - uv_rot).abs().max().item() < 0.01


def test_se2_affine_with_distortion_is_close():
    """With SPEED+'s lens the affine is exact for the radial part; tangential terms cost < 1 px."""
    K, dist = speedplus_camera()
    R, t, theta = _random_pose(1)
    R2, t2 = g.se2_rotate_pose(R, t, theta)
    uv = g.project_points(_keypoints_cam(R, t), K, dist)
    uv_rot = g.project_points(_keypoints_cam(R2, t2), K, dist)
    A = g.se2_image_affine(K, theta)
    assert (g.apply_affine(A[:, None], uv) - uv_rot).abs().max().item() < 1.0


def test_se2_label_transform_is_a_camera_roll():
    R, t, theta = _random_pose(2)
    R2, t2 = g.se2_rotate_pose(R, t, theta)
    torch.testing.assert_close(t2.norm(dim=-1), t.norm(dim=-1))
    torch.testing.assert_close(t2[:, 2], t[:, 2])
    torch.testing.assert_close(g.geodesic_angle(R, R2), theta.abs())
    back_R, back_t = g.se2_rotate_pose(R2, t2, -theta)
    torch.testing.assert_close(back_R, R)
    torch.testing.assert_close(back_t, t)


def test_se2_keeps_principal_point_fixed():
    K, _ = speedplus_camera()
    A = g.se2_image_affine(K, torch.tensor(0.7, dtype=torch.float64))
    pp = K[:2, 2]
    torch.testing.assert_close(g.apply_affine(A, pp), pp)
