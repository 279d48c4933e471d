"""The numpy twins of the crop affines (the data workers' per-view path) agree with torch."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from paidvit.geometry import (
    compose_affine,
    compose_affine_np,
    crop_to_input_affine,
    crop_to_input_affine_np,
    invert_affine,
    invert_affine_np,
)


def test_numpy_twins_match_the_torch_affines() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        crop = np.array([*rng.uniform(-100, 2000, 2), rng.uniform(8, 3000)])
        out = int(rng.integers(16, 513))
        A, B = rng.normal(size=(2, 2, 3)) * (1, 1, 100)
        expected = crop_to_input_affine(torch.from_numpy(crop), out).numpy()
        np.testing.assert_array_equal(crop_to_input_affine_np(crop, out), expected)
        np.testing.assert_allclose(compose_affine_np(A, B),
                                   compose_affine(*map(torch.from_numpy, (A, B))).numpy(),
                                   rtol=1e-13, atol=1e-10)  # fmt: skip
        np.testing.assert_allclose(invert_affine_np(A), invert_affine(torch.from_numpy(A)).numpy(),
                                   rtol=1e-12, atol=1e-10)  # fmt: skip


def test_a_scale_and_shift_inverts_exactly_as_lapack_does() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        (a, d), (b, c) = rng.uniform(0.01, 100, 2), rng.uniform(-3000, 3000, 2)
        A = np.array([[a, 0.0, b], [0.0, d, c]])
        lin_inv = np.linalg.inv(A[:, :2])
        expected = np.concatenate((lin_inv, -(lin_inv @ A[:, 2])[:, None]), 1)
        np.testing.assert_array_equal(invert_affine_np(A), expected)


def test_a_singular_linear_part_is_refused() -> None:
    for M in ([[1.0, 2.0], [2.0, 4.0]], [[0.0, 0.0], [0.0, 1.0]]):
        with pytest.raises(np.linalg.LinAlgError):
            invert_affine_np(np.array([[*M[0], 1.0], [*M[1], 2.0]]))
