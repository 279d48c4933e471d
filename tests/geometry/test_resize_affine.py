"""resize_affine: the pixel map of a resized image (pixel-centre convention)."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from paidvit.geometry import apply_affine, crop_to_input_affine, resize_affine, scale_intrinsics


def test_resize_affine_is_the_intrinsics_scaling_and_batches() -> None:
    scale = torch.tensor([0.5, 0.25, 2.0], dtype=torch.float64)
    A = resize_affine(scale)
    assert A.shape == (3, 2, 3)
    K = torch.tensor([[3000.0, 0, 960], [0, 2990, 600], [0, 0, 1]], dtype=torch.float64)
    for a, s in zip(A, scale.tolist(), strict=True):
        torch.testing.assert_close(a @ K, scale_intrinsics(K, s, s)[:2])


def test_resize_affine_matches_cv2_area_downscaling() -> None:
    """A bright pixel block lands where the affine says after cv2.resize(INTER_AREA)."""
    image = np.zeros((64, 96), np.float32)
    image[20:28, 40:48] = 1.0  # centre (43.5, 23.5) in full-image pixels
    small = cv2.resize(image, (24, 16), interpolation=cv2.INTER_AREA)
    ys, xs = np.nonzero(small)
    centre = torch.tensor([[xs.mean(), ys.mean()]], dtype=torch.float64)
    mapped = apply_affine(resize_affine(torch.tensor(0.25, dtype=torch.float64)),
                          torch.tensor([[43.5, 23.5]], dtype=torch.float64))  # fmt: skip
    torch.testing.assert_close(mapped, centre)


def test_crop_affine_of_a_resized_image_composes() -> None:
    crop = torch.tensor([100.0, 80.0, 64.0], dtype=torch.float64)
    A_small = crop_to_input_affine(crop, 16)
    A_big = crop_to_input_affine(crop, 64)
    uv = torch.tensor([[90.0, 70.0], [120.3, 99.9]], dtype=torch.float64)
    big_then_resize = apply_affine(resize_affine(torch.tensor(0.25, dtype=torch.float64)),
                                   apply_affine(A_big, uv))  # fmt: skip
    torch.testing.assert_close(apply_affine(A_small, uv), big_then_resize)
