"""The consistency terms' pixel unit: the crop side (training) or the teacher's keypoint
spread (adaptation), under which a target moved farther away gains nothing."""

from __future__ import annotations

import pytest
import torch

from paidvit.losses.keypoints import consistency_scale, keypoint_disagreement, keypoint_spread


def _pair(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    teacher = torch.rand(3, 11, 2, generator=g, dtype=torch.float64) * 100 + 50
    return teacher + torch.randn(3, 11, 2, generator=g, dtype=torch.float64) * 2, teacher


def test_the_spread_is_the_rms_distance_from_the_centroid():
    uv = torch.tensor([[[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [2.0, 2.0]]])
    assert keypoint_spread(uv).item() == pytest.approx(2**0.5)


def test_shrinking_both_projections_lowers_the_crop_unit_loss_only():
    """Shrinking both keypoint sets about the principal point by 2 (the target twice as
    far) halves every pixel difference: the crop-side loss falls, the teacher-spread loss
    stays the same (to rounding)."""
    student, teacher = _pair()
    centre = torch.tensor([160.0, 100.0], dtype=torch.float64)
    far_s, far_t = (student - centre) / 2 + centre, (teacher - centre) / 2 + centre
    crop = torch.full((3,), 224.0, dtype=torch.float64)

    def loss(s, t, scale):
        return keypoint_disagreement(s, t, consistency_scale(t, crop, scale), beta=1e-3)

    assert loss(far_s, far_t, "crop") < 0.6 * loss(student, teacher, "crop")
    assert loss(far_s, far_t, "teacher").item() == pytest.approx(
        loss(student, teacher, "teacher").item(), rel=1e-9
    )


def test_the_teacher_unit_carries_no_gradient_to_the_teacher():
    student, teacher = _pair(1)
    teacher.requires_grad_(True)
    unit = consistency_scale(teacher, torch.ones(3), "teacher")
    assert not unit.requires_grad
