"""encode_pose / recover_pose are exact inverses; crops and the depth reference."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings

from paidvit import geometry as g
from paidvit.constants import SPEEDPLUS_IMAGE_SIZE, TANGO_KEYPOINTS_M

from .conftest import DTYPES, poses_in_view, speedplus_camera

# (rotation error rad, relative translation error) bounds
TOL = {torch.float64: (1e-8, 1e-8), torch.float32: (2e-5, 2e-5)}


def _crops_for(R, t, K, dist, pad=1.2):
    kp = torch.tensor(TANGO_KEYPOINTS_M, dtype=R.dtype)
    x_cam = torch.einsum("nij,kj->nki", R, kp) + t[:, None]
    pts = torch.cat((x_cam, t[:, None]), dim=1)
    uv = g.project_points(pts, K, dist)
    return g.crop_from_box(g.box_from_points(uv, SPEEDPLUS_IMAGE_SIZE), pad)


@pytest.mark.parametrize("rotation_target", ["apparent", "camera"])
@pytest.mark.parametrize("dtype", DTYPES)
@settings(max_examples=40, deadline=None)
@given(pose=poses_in_view(n=16))
def test_encode_recover_exact_inverse(pose, dtype, rotation_target):
    R = torch.tensor(pose[0], dtype=dtype)
    t = torch.tensor(pose[1], dtype=dtype)
    K, dist = speedplus_camera(dtype)
    crop = _crops_for(R, t, K, dist)
    U, r6d = g.encode_pose(R, t, K, dist, crop, depth_ref_m=1.0, rotation_target=rotation_target)
    R2, t2 = g.recover_pose(U, r6d, K, dist, crop, depth_ref_m=1.0, rotation_target=rotation_target)
    rot_tol, trans_tol = TOL[dtype]
    assert g.geodesic_angle(R2, R).max().item() < rot_tol
    assert ((t2 - t).norm(dim=-1) / t.norm(dim=-1)).max().item() < trans_tol


def test_targets_are_scale_free_in_the_crop():
    """Z_ref is crop-scaled: zooming the crop (same centre) keeps Uz = log(Z s / (f D_ref))."""
    K, dist = speedplus_camera()
    R = torch.eye(3, dtype=torch.float64)[None]
    t = torch.tensor([[0.3, -0.2, 8.0]], dtype=torch.float64)
    crop = torch.tensor([[1000.0, 560.0, 300.0]], dtype=torch.float64)
    U1, _ = g.encode_pose(R, t, K, dist, crop, depth_ref_m=1.0)
    U2, _ = g.encode_pose(R, t, K, dist, crop * torch.tensor([1, 1, 2.0], dtype=torch.float64))
    torch.testing.assert_close(
        U2[:, 2] - U1[:, 2], torch.log(torch.tensor([2.0], dtype=torch.float64))
    )
    f_mean = 0.5 * (K[0, 0] + K[1, 1])
    torch.testing.assert_close(U1[:, 2], torch.log(8.0 * 300.0 / (f_mean * 1.0)).reshape(1))


def test_U_xy_is_the_distorted_projection_relative_to_the_crop():
    K, dist = speedplus_camera()
    t = torch.tensor([[2.0, 1.2, 6.0]], dtype=torch.float64)  # far off-axis: distortion matters
    crop = torch.tensor([[1500.0, 900.0, 250.0]], dtype=torch.float64)
    U, _ = g.encode_pose(torch.eye(3, dtype=torch.float64)[None], t, K, dist, crop)
    uv = g.project_points(t, K, dist)
    torch.testing.assert_close(U[:, :2], (uv - crop[:, :2]) / crop[:, 2:])
    U_pin, _ = g.encode_pose(torch.eye(3, dtype=torch.float64)[None], t, K, None, crop)
    assert (U - U_pin)[:, :2].abs().max() * 250 > 5  # pixels: the distortion is in the target


def test_recover_pose_gradcheck_float64():
    K, dist = speedplus_camera()
    crop = torch.tensor([[900.0, 640.0, 280.0]], dtype=torch.float64)
    U = torch.tensor([[0.05, -0.02, 0.3]], dtype=torch.float64, requires_grad=True)
    r6d = torch.randn(1, 6, dtype=torch.float64, requires_grad=True)

    def f(U, r6d):
        R, t = g.recover_pose(U, r6d, K, dist, crop)
        return torch.cat((R.flatten(-2), t), dim=-1)

    assert torch.autograd.gradcheck(f, (U, r6d))


def test_crop_affine_maps_crop_square_onto_input():
    crop = torch.tensor([[100.0, 50.0, 40.0]], dtype=torch.float64)
    A = g.crop_to_input_affine(crop, out_size=224)
    corners = torch.tensor([[[80.0, 30.0], [120.0, 70.0], [100.0, 50.0]]], dtype=torch.float64)
    got = g.apply_affine(A[:, None], corners)
    torch.testing.assert_close(
        got[0], torch.tensor([[-0.5, -0.5], [223.5, 223.5], [111.5, 111.5]], dtype=torch.float64)
    )
    Ainv = g.invert_affine(A)
    torch.testing.assert_close(g.apply_affine(Ainv[:, None], got), corners)
    eye = g.compose_affine(Ainv, A)
    torch.testing.assert_close(eye, torch.tensor([[[1.0, 0, 0], [0, 1.0, 0]]], dtype=torch.float64))


def test_crop_from_box_is_square_padded_and_centred():
    box = torch.tensor([[10.0, 20.0, 110.0, 60.0]])
    crop = g.crop_from_box(box, pad=1.2)
    torch.testing.assert_close(crop, torch.tensor([[60.0, 40.0, 120.0]]))


def test_box_from_points_clips_to_the_image():
    uv = torch.tensor([[[-50.0, 10.0], [2500.0, 1300.0]]])
    box = g.box_from_points(uv, (1920, 1200))
    torch.testing.assert_close(box, torch.tensor([[-0.5, 10.0, 1919.5, 1199.5]]))


def test_invalid_rotation_target_is_rejected():
    K, dist = speedplus_camera()
    with pytest.raises(ValueError, match="rotation_target"):
        g.encode_pose(
            torch.eye(3)[None].double(),
            torch.tensor([[0, 0, 5.0]]).double(),
            K,
            dist,
            torch.tensor([[960.0, 600, 100]]).double(),
            rotation_target="allocentric",
        )
