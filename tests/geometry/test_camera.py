"""Projection and undistortion against OpenCV over the whole SPEED+ image."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from hypothesis import given, settings

from paidvit import geometry as g
from paidvit.constants import SPEEDPLUS_IMAGE_SIZE

from .conftest import DTYPES, poses_in_view, speedplus_camera

PX_TOL = {torch.float64: 1e-6, torch.float32: 1e-3}
"""Agreement with OpenCV in pixels (float32: ~1e-4 px measured at 1920 px)."""

CV_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)


def _pixel_grid(step: int = 16) -> np.ndarray:
    w, h = SPEEDPLUS_IMAGE_SIZE
    u, v = np.meshgrid(
        np.arange(0, w, step, dtype=np.float64), np.arange(0, h, step, dtype=np.float64)
    )
    corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], dtype=np.float64)
    return np.concatenate((np.stack((u.ravel(), v.ravel()), 1), corners))


@pytest.mark.parametrize("dtype", DTYPES)
@settings(max_examples=25, deadline=None)
@given(pose=poses_in_view(n=16))
def test_project_points_matches_cv2(pose, dtype):
    from paidvit.constants import TANGO_KEYPOINTS_M

    R, t = pose
    x_obj = np.asarray(TANGO_KEYPOINTS_M)
    x_cam = np.einsum("nij,kj->nki", R, x_obj) + t[:, None]
    keep = x_cam[..., 2] > 0.5
    x_cam = x_cam[keep]
    K, dist = speedplus_camera(dtype)
    uv = g.project_points(torch.tensor(x_cam, dtype=dtype), K, dist).double().numpy()
    ref, _ = cv2.projectPoints(
        x_cam, np.zeros(3), np.zeros(3), K.double().numpy(), dist.double().numpy()
    )
    np.testing.assert_allclose(uv, ref[:, 0], atol=PX_TOL[dtype], rtol=0)


@pytest.mark.parametrize("dtype", DTYPES)
def test_undistort_points_matches_cv2_over_the_whole_image(dtype):
    uv = _pixel_grid()
    K, dist = speedplus_camera(dtype)
    xy = g.undistort_points(torch.tensor(uv, dtype=dtype), K, dist).double().numpy()
    ref = cv2.undistortPoints(
        uv[:, None], K.double().numpy(), dist.double().numpy(), criteria=CV_CRITERIA
    )
    err_px = np.abs(xy - ref[:, 0]).max() * K[0, 0].item()
    assert err_px < PX_TOL[dtype]


@pytest.mark.parametrize("dtype", DTYPES)
def test_project_undistort_round_trip(dtype):
    uv = torch.tensor(_pixel_grid(24), dtype=dtype)
    K, dist = speedplus_camera(dtype)
    xy = g.undistort_points(uv, K, dist)
    ray = torch.cat((xy, torch.ones_like(xy[:, :1])), dim=-1) * 7.0
    back = g.project_points(ray, K, dist)
    assert (back - uv).abs().max().item() < PX_TOL[dtype]


def test_distortion_is_not_negligible():
    """The SPEED+ lens moves corner pixels by tens of pixels: a pinhole model is wrong."""
    K, dist = speedplus_camera()
    corner = torch.tensor([[0.0, 0.0]], dtype=torch.float64)
    shift = (g.undistort_points(corner, K, dist) - g.undistort_points(corner, K, None)).abs().max()
    assert shift.item() * K[0, 0].item() > 10.0


def test_undistort_gradcheck_float64():
    K, dist = speedplus_camera()
    uv = torch.tensor([[100.0, 50.0], [1800.0, 1100.0], [960.0, 600.0]], dtype=torch.float64)
    uv.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p: g.undistort_points(p, K, dist), (uv,))


def test_broadcasting_of_intrinsics_over_points():
    K, dist = speedplus_camera()
    K2 = torch.stack((K, K * torch.tensor([[2.0, 1, 1], [1, 2, 1], [1, 1, 1]], dtype=K.dtype)))
    pts = torch.tensor([[[0.1, 0.2, 5.0]] * 3] * 2, dtype=torch.float64)  # (2, 3, 3)
    uv = g.project_points(pts, K2[:, None], dist)
    assert uv.shape == (2, 3, 2)
    torch.testing.assert_close(uv[0, 0], g.project_points(pts[0, 0], K, dist))
    assert not torch.allclose(uv[0, 0], uv[1, 0])


def test_scale_intrinsics_pixel_centre_convention():
    K, _ = speedplus_camera()
    Ks = g.scale_intrinsics(K, 0.5, 0.5)
    x = torch.tensor([0.05, -0.03, 1.0], dtype=torch.float64)
    uv_full = g.project_points(x, K)
    uv_half = g.project_points(x, Ks)
    torch.testing.assert_close(uv_half, (uv_full + 0.5) * 0.5 - 0.5)
