"""The fast max pooling of hybrid stems gives max_pool2d's values and gradients exactly."""

from __future__ import annotations

import pytest
import torch
from timm.layers.pool2d_same import MaxPool2dSame
from torch import nn

from paidvit.models.fastpool import FastMaxPool2d, use_fast_max_pool

CASES = [
    ((2, 5, 48, 48), 3, 2),
    ((2, 5, 47, 33), 3, 2),
    ((1, 3, 10, 11), 2, 2),
    ((1, 4, 9, 9), 3, 1),
]


@pytest.mark.parametrize("shape, kernel, stride", CASES)
@pytest.mark.parametrize("same", [True, False])
def test_values_and_gradients_equal_max_pool(shape, kernel, stride, same):
    reference = MaxPool2dSame(kernel, stride) if same else nn.MaxPool2d(kernel, stride, 1)
    fast = FastMaxPool2d(kernel, stride, "same" if same else 1)
    x = torch.randn(*shape, generator=torch.Generator().manual_seed(0)).relu()  # many ties at 0
    a, b = x.clone().requires_grad_(), x.clone().requires_grad_()
    expected, got = reference(a), fast(b)
    assert torch.equal(expected, got)
    grad = torch.randn_like(expected)
    expected.backward(grad)
    got.backward(grad)
    assert torch.equal(a.grad, b.grad)  # to the same maximal input of each window
    with torch.no_grad():
        assert torch.equal(fast(x), expected)  # the strided-views path


def test_non_finite_inputs_pool_like_max_pool():
    x = torch.randn(1, 2, 8, 8)
    x[0, 0, 2, 3] = float("nan")
    x[0, 1, 5, 5] = float("inf")
    with torch.no_grad():
        assert torch.equal(FastMaxPool2d(3, 2, "same")(x).isnan(), MaxPool2dSame(3, 2)(x).isnan())
        assert torch.equal(FastMaxPool2d(3, 2, "same")(x).isinf(), MaxPool2dSame(3, 2)(x).isinf())


def test_only_equivalent_pools_are_swapped():
    model = nn.Sequential(
        MaxPool2dSame(3, 2),
        nn.Sequential(nn.MaxPool2d(2, 2)),
        nn.MaxPool2d(3, 2, ceil_mode=True),  # no exact equivalent: kept
        nn.MaxPool2d(3, 2, dilation=2),  # kept
    )
    assert use_fast_max_pool(model) == 2
    assert isinstance(model[0], FastMaxPool2d) and isinstance(model[1][0], FastMaxPool2d)
    assert type(model[2]) is nn.MaxPool2d and type(model[3]) is nn.MaxPool2d


def test_the_hybrid_backbone_uses_it():
    from paidvit.config import BackboneConfig
    from paidvit.models.backbone import VitBackbone

    backbone = VitBackbone(BackboneConfig(name="vit_tiny_r_s16_p8_224", img_size=64))
    pools = [m for m in backbone.modules() if isinstance(m, nn.MaxPool2d | FastMaxPool2d)]
    assert pools and all(isinstance(m, FastMaxPool2d) for m in pools)
