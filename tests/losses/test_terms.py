"""Each loss term against a value computed by hand on a small input."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

from paidvit.constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS, TANGO_KEYPOINTS_M
from paidvit.geometry import axis_angle_to_rotmat, rotz, se2_rotate_pose
from paidvit.losses import (
    illum_loss,
    mask_loss,
    mid_nll_loss,
    mid_smooth_l1_loss,
    orth_loss,
    ppc_loss,
    project_keypoints,
    rotation_loss,
    se2_loss,
    translation_loss,
)

D = torch.float64


def _smooth_l1(x: float, beta: float) -> float:
    return 0.5 * x * x / beta if abs(x) < beta else abs(x) - 0.5 * beta


def test_rotation_loss_is_the_mean_geodesic_angle():
    R_pred = torch.stack(
        (rotz(torch.tensor(0.3, dtype=D)), axis_angle_to_rotmat(torch.tensor([0.5, 0, 0], dtype=D)))
    )
    assert rotation_loss(R_pred, torch.eye(3, dtype=D).expand(2, 3, 3)).item() == pytest.approx(0.4)


def test_translation_loss():
    t_gt = torch.tensor([[0.0, 0.0, 5.0]], dtype=D)
    t_pred = t_gt + torch.tensor([[0.01, 0.2, -1.0]], dtype=D)
    # 0.5·0.01²/0.05 = 0.001; 0.2 − 0.025 = 0.175; 1.0 − 0.025 = 0.975
    assert translation_loss(t_pred, t_gt, 0.05).item() == pytest.approx((0.001 + 0.175 + 0.975) / 3)


def test_mid_smooth_l1_weights_u_and_r6d_as_two_means():
    target = torch.zeros(1, 9, dtype=D)
    pose = torch.tensor([[0.3, 0, 0, 0.6, 0, 0, 0, 0, 0]], dtype=D)
    beta = 0.1
    expected = _smooth_l1(0.3, beta) / 3 + _smooth_l1(0.6, beta) / 6
    assert mid_smooth_l1_loss(pose, target, beta).item() == pytest.approx(expected)


def test_mid_nll_value_and_clamp():
    target = torch.zeros(1, 9, dtype=D)
    pose = torch.full((1, 9), 2.0, dtype=D)  # residual² = 4
    v = torch.full((1, 9), math.log(4.0), dtype=D)
    # ½·¼·4 + ½·ln 4 per value
    assert mid_nll_loss(pose, v, target, -8, 8).item() == pytest.approx(0.5 + 0.5 * math.log(4))
    v_big = torch.full((1, 9), 100.0, dtype=D, requires_grad=True)
    value = mid_nll_loss(pose, v_big, target, -8, 8)
    assert value.item() == pytest.approx(0.5 * math.exp(-8) * 4 + 0.5 * 8)
    value.backward()
    assert torch.all(v_big.grad == 0)  # outside the clamp v gets no gradient


def test_mask_loss_bce_plus_dice_and_has_mask():
    logits = torch.zeros(2, 1, 2, 2, dtype=D)  # p = 0.5 everywhere
    mask = torch.tensor([[1.0, 1.0], [0.0, 0.0]], dtype=D).expand(2, 1, 2, 2).clone()
    # BCE = ln 2; Dice = (2·0.5·2 + 1) / (0.5·4 + 2 + 1) = 3/5
    expected = math.log(2) + (1 - 3 / 5)
    has = torch.tensor([True, True])
    assert mask_loss(logits, mask, has).item() == pytest.approx(expected)
    logits[1] = 50 * (2 * mask[1] - 1)  # a (near) perfect second image ...
    assert mask_loss(logits, mask, has).item() == pytest.approx(expected / 2, rel=1e-6)
    assert mask_loss(logits, mask, torch.tensor([True, False])).item() == pytest.approx(expected)
    assert mask_loss(logits, mask, torch.tensor([False, False])).item() == 0.0
    with pytest.raises(ValueError, match="differ"):
        mask_loss(logits, mask[..., :1], has)


def test_illum_loss():
    pred = torch.tensor([[0.5, 0.0]], dtype=D)
    target = torch.tensor([[0.0, 0.01]], dtype=D)
    expected = (_smooth_l1(0.5, 0.05) + _smooth_l1(0.01, 0.05)) / 2
    assert illum_loss(pred, target, 0.05).item() == pytest.approx(expected)


def test_orth_loss():
    S = torch.randn(2, 5, 8, dtype=D)
    l = torch.randn(2, 5, 8, dtype=D)
    l_orth = l - (l * S).sum(-1, keepdim=True) / (S * S).sum(-1, keepdim=True) * S
    assert orth_loss(S, l_orth).item() == pytest.approx(0.0, abs=1e-12)
    assert orth_loss(S, -3 * S).item() == pytest.approx(1.0)
    a = torch.tensor([[[1.0, 0.0]]], dtype=D)
    b = torch.tensor([[[1.0, 1.0]]], dtype=D)
    assert orth_loss(a, b).item() == pytest.approx(1 / math.sqrt(2))


def _camera(B: int):
    K = torch.tensor(SPEEDPLUS_CAMERA_MATRIX, dtype=D).expand(B, 3, 3)
    dist = torch.tensor(SPEEDPLUS_DIST_COEFFS, dtype=D).expand(B, 5)
    return K, dist


def test_project_keypoints_matches_opencv():
    R = axis_angle_to_rotmat(torch.tensor([[0.3, -1.2, 0.4]], dtype=D))
    t = torch.tensor([[0.4, -0.3, 7.0]], dtype=D)
    K, dist = _camera(1)
    rvec, _ = cv2.Rodrigues(R[0].numpy())
    ref, _ = cv2.projectPoints(
        np.array(TANGO_KEYPOINTS_M), rvec, t[0].numpy(), K[0].numpy(), dist[0].numpy()
    )
    np.testing.assert_allclose(project_keypoints(R, t, K, dist)[0].numpy(), ref[:, 0], atol=1e-8)
    # a pose with keypoints behind the camera still gives finite pixels
    assert project_keypoints(R, torch.tensor([[0.0, 0.0, 0.01]], dtype=D), K, dist).isfinite().all()


def test_ppc_loss_value_and_stop_gradient():
    B, f, s, beta = 1, 1000.0, 100.0, 0.01
    K = torch.tensor([[f, 0, 500], [0, f, 400], [0, 0, 1]], dtype=D).expand(B, 3, 3)
    crop = torch.tensor([[500.0, 400.0, s]], dtype=D)
    R_w = torch.eye(3, dtype=D).expand(B, 3, 3)
    t_w = torch.tensor([[0.0, 0.0, 10.0]], dtype=D, requires_grad=True)
    t_s = (t_w.detach() + torch.tensor([[0.05, 0.0, 0.0]], dtype=D)).requires_grad_()
    # pinhole: keypoint k moves by f·0.05/z_k in u only, z_k = 10 + Z_k
    du = [f * 0.05 / (10 + z) / s for (_, _, z) in TANGO_KEYPOINTS_M]
    expected = sum(_smooth_l1(d, beta) for d in du) / (2 * len(du))
    value = ppc_loss(R_w, t_s, R_w, t_w, K, None, crop, beta)
    assert value.item() == pytest.approx(expected)
    value.backward()
    assert t_w.grad is None or torch.all(t_w.grad == 0)
    assert t_s.grad.abs().sum() > 0


def test_se2_loss_is_zero_for_the_exact_rotated_pose_and_maps_back_with_rz_transpose():
    B = 3
    K, dist = _camera(B)
    R = axis_angle_to_rotmat(
        torch.tensor([[0.3, -1.2, 0.4], [2.0, 0.1, 0.0], [0.0, 0.0, 1.0]], dtype=D)
    )
    t = torch.tensor([[0.4, -0.3, 7.0], [-0.5, 0.2, 5.0], [0.0, 0.0, 9.0]], dtype=D)
    crop = torch.tensor([[1100.0, 500.0, 400.0]] * B, dtype=D)
    theta = torch.tensor([0.7, -2.0, 3.0], dtype=D)
    R_rot, t_rot = se2_rotate_pose(R, t, theta)
    assert se2_loss(R_rot, t_rot, theta, R, t, K, dist, crop, 0.01).item() == pytest.approx(
        0.0, abs=1e-12
    )
    assert (
        se2_loss(R_rot, t_rot, -theta, R, t, K, dist, crop, 0.01).item() > 0.05
    )  # wrong way round
    # stop-gradient on the plain view
    t_plain = t.clone().requires_grad_()
    t_pred = t_rot.clone().requires_grad_()
    se2_loss(R_rot, t_pred + 0.1, theta, R, t_plain, K, dist, crop, 0.01).backward()
    assert t_plain.grad is None and t_pred.grad.abs().sum() > 0
