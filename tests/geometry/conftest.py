"""Shared strategies for the geometry property tests."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import strategies as st

from paidvit.constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS, SPEEDPLUS_IMAGE_SIZE

DTYPES = (torch.float64, torch.float32)


def speedplus_camera(dtype: torch.dtype = torch.float64) -> tuple[torch.Tensor, torch.Tensor]:
    return (
        torch.tensor(SPEEDPLUS_CAMERA_MATRIX, dtype=dtype),
        torch.tensor(SPEEDPLUS_DIST_COEFFS, dtype=dtype),
    )


@st.composite
def unit_quaternions(draw, n: int = 8) -> np.ndarray:
    """(n, 4) unit quaternions, wxyz, roughly uniform on SO(3)."""
    seed = draw(st.integers(0, 2**31 - 1))
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@st.composite
def poses_in_view(draw, n: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """(R (n, 3, 3), t (n, 3)): random rotations, body origin anywhere in the image, 2–50 m."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    from scipy.spatial.transform import Rotation

    R = Rotation.random(n, random_state=rng).as_matrix()
    w, h = SPEEDPLUS_IMAGE_SIZE
    uv = np.stack((rng.uniform(0, w - 1, n), rng.uniform(0, h - 1, n)), axis=1)
    depth = rng.uniform(2.0, 50.0, n)
    import cv2

    K, dist = speedplus_camera()
    xy = cv2.undistortPoints(
        uv[:, None],
        K.numpy(),
        dist.numpy(),
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15),
    )[:, 0]
    t = np.concatenate((xy * depth[:, None], depth[:, None]), axis=1)
    return R, t


@pytest.fixture(params=DTYPES, ids=lambda d: str(d).split(".")[-1])
def dtype(request) -> torch.dtype:
    return request.param
