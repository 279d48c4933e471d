"""box_iou against torchvision's reference and hand-computed cases."""

from __future__ import annotations

import pytest
import torch
from torchvision.ops import box_iou as tv_box_iou

from paidvit.geometry import box_iou


def test_hand_computed_cases():
    a = torch.tensor([0.0, 0.0, 2.0, 2.0])
    assert box_iou(a, a) == 1
    assert box_iou(a, torch.tensor([1.0, 1.0, 3.0, 3.0])) == pytest.approx(1 / 7)
    assert box_iou(a, torch.tensor([2.0, 0.0, 4.0, 2.0])) == 0  # touching edges
    assert box_iou(a, torch.tensor([5.0, 5.0, 6.0, 6.0])) == 0
    assert box_iou(a, torch.tensor([1.0, 1.0, 1.0, 1.0])) == 0  # degenerate


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_matches_torchvision_and_broadcasts(dtype):
    g = torch.Generator().manual_seed(0)
    lo = torch.rand(20, 2, generator=g, dtype=dtype) * 100
    boxes = torch.cat((lo, lo + 1 + torch.rand(20, 2, generator=g, dtype=dtype) * 60), dim=-1)
    want = tv_box_iou(boxes, boxes)  # (20, 20) pairwise
    got = box_iou(boxes[:, None], boxes[None, :])
    torch.testing.assert_close(got, want)
    assert got.dtype == dtype
