"""The consistency terms with rotation and translation compared one at a time (split)."""

from __future__ import annotations

import math

import pytest
import torch

from paidvit.losses import ppc_loss, se2_loss

K = torch.tensor([[[800.0, 0.0, 320.0], [0.0, 800.0, 200.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
CROP = torch.tensor([[320.0, 200.0, 200.0]], dtype=torch.float64)
T_TEACHER = torch.tensor([[0.1, -0.05, 8.0]], dtype=torch.float64)


def _rz(degrees: float) -> torch.Tensor:
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return torch.tensor([[[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)


def _ppc(R_student, t_student, split: bool) -> torch.Tensor:
    return ppc_loss(R_student, t_student, _rz(0.0), T_TEACHER, K, None, CROP, 0.01, "crop", split)


def test_joint_rewards_moving_a_wrong_rotation_away_and_split_does_not():
    R_wrong = _rz(60.0)  # the student's rotation is off by 60° about the optical axis
    near, far = T_TEACHER, T_TEACHER * 1.3
    assert _ppc(R_wrong, far, split=False) < _ppc(R_wrong, near, split=False)
    assert _ppc(R_wrong, far, split=True) > _ppc(R_wrong, near, split=True)


def test_split_gives_no_depth_gradient_at_the_teacher_s_translation():
    t = T_TEACHER.clone().requires_grad_(True)
    _ppc(_rz(60.0), t, split=True).backward()
    assert torch.count_nonzero(t.grad) == 0
    t.grad = None
    _ppc(_rz(60.0), t, split=False).backward()
    assert t.grad[0, 2] < 0  # the joint form pushes the depth out


@pytest.mark.parametrize("split", [False, True])
def test_both_forms_vanish_on_agreement_and_se2_maps_back(split):
    assert _ppc(_rz(0.0), T_TEACHER, split).item() == 0.0
    theta = torch.tensor([0.7], dtype=torch.float64)
    R_rot, t_rot = _rz(math.degrees(0.7)), (T_TEACHER @ _rz(math.degrees(0.7))[0].T)
    loss = se2_loss(R_rot, t_rot, theta, _rz(0.0), T_TEACHER, K, None, CROP, 0.01, "crop", split)
    assert loss.item() == pytest.approx(0.0, abs=1e-12)
