"""The crops' outline of an unlabelled image: the box itself, and what it becomes turned."""

from __future__ import annotations

import math

import pytest
import torch

from paidvit.adapt.data import box_outline_points
from paidvit.data.views import Outline, outline_box
from paidvit.geometry import se2_image_affine

BOX = torch.tensor([100.0, 50.0, 300.0, 150.0], dtype=torch.float64)  # 200 × 100 px


def _turned_box(kind: str, degrees: float) -> torch.Tensor:
    K = torch.tensor([[500.0, 0, 200.0], [0, 500.0, 100.0], [0, 0, 1]], dtype=torch.float64)
    theta = torch.tensor(math.radians(degrees), dtype=torch.float64)
    outline = Outline(box_outline_points(BOX, kind), 0.0, from_mask=False)
    return outline_box(outline, se2_image_affine(K, theta), math.radians(degrees))


@pytest.mark.parametrize("kind", ["corners", "ellipse"])
def test_the_unturned_outline_has_the_box_as_its_box(kind):
    assert torch.allclose(_turned_box(kind, 0.0), BOX, atol=1e-9)


def test_turned_by_90_degrees_both_outlines_swap_the_sides():
    for kind in ("corners", "ellipse"):
        x1, y1, x2, y2 = _turned_box(kind, 90.0).tolist()
        assert (x2 - x1, y2 - y1) == pytest.approx((100.0, 200.0), abs=1e-6)


def test_turned_by_45_degrees_the_ellipse_box_is_the_exact_ellipse_s():
    # The corners' box grows by (w + h)/√2 per side; the ellipse's by √((w² + h²)/2).
    w, h = 200.0, 100.0
    x1, y1, x2, y2 = _turned_box("corners", 45.0).tolist()
    assert (x2 - x1, y2 - y1) == pytest.approx(((w + h) / math.sqrt(2),) * 2, rel=1e-9)
    x1, y1, x2, y2 = _turned_box("ellipse", 45.0).tolist()
    exact = math.sqrt((w**2 + h**2) / 2)
    assert exact * (1 - 2e-3) <= x2 - x1 <= exact and exact * (1 - 2e-3) <= y2 - y1 <= exact


@pytest.mark.parametrize("region", [True, False])
def test_the_adaptation_source_follows_data_region_decode(speedplus_mini, region):
    from paidvit.adapt.data import BoxOutlineSource
    from paidvit.data import open_speedplus

    camera = open_speedplus(speedplus_mini).camera
    assert BoxOutlineSource(camera, {}, True, "ellipse", region).region_decode is region
