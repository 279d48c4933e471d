"""The synthetic camera: SPEED+ intrinsics at any size and the exact distortion remap."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from paidvit import geometry
from paidvit.constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS
from paidvit.synth import distortion_remap, speedplus_camera

SIZES = [(640, 400), (320, 200), (500, 500)]
FULL = pytest.param((1920, 1200), marks=pytest.mark.slow)
"""The full-size map takes ~5 s to build on 2 cores; its maths is the same at every size."""


def test_full_size_camera_is_the_speedplus_camera():
    cam = speedplus_camera((1920, 1200))
    np.testing.assert_array_equal(cam.K, np.array(SPEEDPLUS_CAMERA_MATRIX))
    np.testing.assert_array_equal(cam.dist, np.array(SPEEDPLUS_DIST_COEFFS))
    data = cam.to_json()
    assert data["ppx"] == pytest.approx(5.86e-6, rel=1e-6)
    assert data["ppy"] == pytest.approx(5.86e-6, rel=1e-6)
    assert (data["Nu"], data["Nv"], data["ccx"], data["ccy"]) == (1920, 1200, 960.0, 600.0)


@pytest.mark.parametrize("size", SIZES)
def test_scaled_camera_is_the_same_lens_with_other_pixels(size):
    cam = speedplus_camera(size)
    data = cam.to_json()
    K_full = torch.tensor(SPEEDPLUS_CAMERA_MATRIX, dtype=torch.float64)
    K_ref = geometry.scale_intrinsics(K_full, size[0] / 1920, size[1] / 1200).numpy()
    np.testing.assert_allclose(np.array(data["cameraMatrix"]), K_ref, rtol=0, atol=1e-12)
    assert data["distCoeffs"] == list(SPEEDPLUS_DIST_COEFFS)
    assert data["fx"] / data["ppx"] == pytest.approx(K_ref[0, 0], rel=1e-12)
    assert data["fy"] / data["ppy"] == pytest.approx(K_ref[1, 1], rel=1e-12)
    # the pixel-centre convention: the image centre stays the image centre
    assert (data["ccx"] + 0.5) / size[0] == pytest.approx((960 + 0.5) / 1920)


def _bilinear(map_xy: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample an (H, W, 2) map at float pixels (N, 2), bilinearly, in float64."""
    x0, y0 = np.floor(uv[:, 0]).astype(int), np.floor(uv[:, 1]).astype(int)
    x0, y0 = np.minimum(x0, map_xy.shape[1] - 2), np.minimum(y0, map_xy.shape[0] - 2)
    fx, fy = (uv[:, 0] - x0)[:, None], (uv[:, 1] - y0)[:, None]
    m = map_xy.astype(np.float64)
    top = m[y0, x0] * (1 - fx) + m[y0, x0 + 1] * fx
    bottom = m[y0 + 1, x0] * (1 - fx) + m[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


@pytest.mark.parametrize("size", [*SIZES, FULL])
def test_remap_sends_each_projected_point_to_its_pinhole_image(size):
    """A body point seen at the distorted pixel p is read from its pinhole projection."""
    cam = speedplus_camera(size)
    remap = distortion_remap(cam)
    rng = np.random.default_rng(0)
    uv_target = rng.uniform((0, 0), (size[0] - 1, size[1] - 1), (500, 2))
    depth = rng.uniform(2.0, 10.0, (500, 1))
    x_cam = np.concatenate((cam.pixel_rays(uv_target) * depth, depth), axis=1)
    uv = cam.project(x_cam)  # distorted pixels, through geometry.project_points
    np.testing.assert_allclose(uv, uv_target, atol=1e-6)
    pinhole = geometry.project_points(
        torch.from_numpy(x_cam), torch.from_numpy(remap.K_render), None
    ).numpy()
    err = np.abs(_bilinear(remap.map_xy, uv) - pinhole).max()
    assert err < 2e-3, f"remap error {err:.2e} render px"


@pytest.mark.parametrize("size", [*SIZES, FULL])
def test_render_area_covers_the_distorted_image(size):
    remap = distortion_remap(speedplus_camera(size))
    w, h = remap.render_size
    assert remap.map_xy.shape == (size[1], size[0], 2)
    assert remap.map_xy[..., 0].min() >= 1 and remap.map_xy[..., 0].max() <= w - 2
    assert remap.map_xy[..., 1].min() >= 1 and remap.map_xy[..., 1].max() <= h - 2
    # barrel distortion: the pinhole render must be wider than the output, but not much
    assert size[0] < w < 1.1 * size[0] + 8 and size[1] < h < 1.1 * size[1] + 8


def test_fixed_point_maps_agree_with_the_float_map():
    remap = distortion_remap(speedplus_camera((640, 400)))
    decoded = remap.map1.astype(np.float64) + np.stack(
        ((remap.map2 & 31) / 32.0, (remap.map2 >> 5) / 32.0), axis=-1
    )
    assert np.abs(decoded - remap.map_xy).max() <= 1 / 64 + 1e-6
