"""Grad-CAM of the pose output on the tiny model."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from paidvit.config import load_config
from paidvit.eval.gradcam import pose_gradcam, vit_reshape_transform
from paidvit.models import build_model

from .labels import TINY_OVERRIDES


@pytest.fixture(scope="module")
def tiny_model():
    torch.manual_seed(0)
    cfg = load_config("configs/g3.yaml", TINY_OVERRIDES)  # 32×32 input, 2×2 patch grid
    return build_model(cfg.model, num_illum_targets=11)


def test_gradcam_is_a_finite_map_of_the_input_size(tiny_model):
    tiny_model.train()
    image = torch.randn(2, 3, 32, 32)
    maps = pose_gradcam(tiny_model, image)
    assert maps.shape == (2, 32, 32) and maps.dtype == np.float32
    assert np.isfinite(maps).all() and maps.min() >= 0.0 and maps.max() <= 1.0 + 1e-6
    assert maps.std() > 0  # not a constant map
    assert tiny_model.training  # mode restored
    assert all(p.grad is None for p in tiny_model.parameters())  # no gradient left behind


def test_gradcam_depends_on_the_chosen_output_and_on_the_image(tiny_model):
    image = torch.randn(1, 3, 32, 32)
    depth, x_shift = pose_gradcam(tiny_model, image, [2]), pose_gradcam(tiny_model, image, [0])
    assert not np.allclose(depth, x_shift)
    other = pose_gradcam(tiny_model, torch.randn(1, 3, 32, 32), [2])
    assert not np.allclose(depth, other)


def test_vit_reshape_drops_prefix_tokens_and_keeps_the_patch_grid():
    tokens = torch.arange(2 * 7 * 3, dtype=torch.float32).reshape(2, 7, 3)  # 1 prefix + 2×3 grid
    fmap = vit_reshape_transform(1, (2, 3))(tokens)
    assert fmap.shape == (2, 3, 2, 3)
    torch.testing.assert_close(fmap[1, :, 1, 2], tokens[1, 1 + 1 * 3 + 2])
