"""Rotation representations: round trips, references (scipy), gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from scipy.spatial.transform import Rotation

from paidvit import geometry as g

from .conftest import DTYPES, unit_quaternions

TOL = {torch.float64: 1e-12, torch.float32: 2e-6}
"""Max abs error on rotation-matrix entries and unit quaternions; float32 is ~20 ulp."""


@pytest.mark.parametrize("dtype", DTYPES)
@settings(max_examples=30, deadline=None)
@given(q=unit_quaternions())
def test_quat_to_rotmat_matches_scipy_hamilton(q, dtype):
    R = g.quat_to_rotmat(torch.tensor(q, dtype=dtype))
    ref = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # scipy is scalar-last
    np.testing.assert_allclose(R.double().numpy(), ref, atol=TOL[dtype] * 2)


@pytest.mark.parametrize("dtype", DTYPES)
@settings(max_examples=30, deadline=None)
@given(q=unit_quaternions())
def test_quat_round_trip_up_to_sign(q, dtype):
    qt = torch.tensor(q, dtype=dtype)
    q2 = g.rotmat_to_quat(g.quat_to_rotmat(qt))
    sign = torch.sign((q2 * qt).sum(-1, keepdim=True))
    assert torch.all(q2[..., 0] >= 0)
    torch.testing.assert_close(q2 * sign, qt, atol=TOL[dtype] * 4, rtol=0)


def test_rotmat_to_quat_near_180_degrees():
    axis = torch.tensor([[1.0, 2.0, -0.5]], dtype=torch.float64)
    axis = axis / axis.norm()
    for angle in (np.pi, np.pi - 1e-9, np.pi - 1e-4):
        R = g.axis_angle_to_rotmat(axis * angle)
        q = g.rotmat_to_quat(R)
        torch.testing.assert_close(g.quat_to_rotmat(q), R, atol=1e-12, rtol=0)


@pytest.mark.parametrize("dtype", DTYPES)
@settings(max_examples=30, deadline=None)
@given(q=unit_quaternions())
def test_rot6d_round_trip_and_column_convention(q, dtype):
    R = g.quat_to_rotmat(torch.tensor(q, dtype=dtype))
    r6d = g.rotmat_to_rot6d(R)
    torch.testing.assert_close(r6d[..., :3], R[..., :, 0])  # first column, not first row
    torch.testing.assert_close(g.rot6d_to_rotmat(r6d), R, atol=TOL[dtype] * 4, rtol=0)


def test_rot6d_gram_schmidt_of_unnormalised_input_is_a_rotation():
    r6d = torch.randn(64, 6, dtype=torch.float64) * 3
    R = g.rot6d_to_rotmat(r6d)
    eye = torch.eye(3, dtype=torch.float64).expand(64, 3, 3)
    torch.testing.assert_close(R.transpose(-1, -2) @ R, eye)
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(64, dtype=torch.float64))
    a1 = r6d[:, :3] / r6d[:, :3].norm(dim=-1, keepdim=True)
    torch.testing.assert_close(R[:, :, 0], a1)  # b1 = n(a1)


@pytest.mark.parametrize("dtype", DTYPES)
@settings(max_examples=30, deadline=None)
@given(q=unit_quaternions(), q2=unit_quaternions())
def test_geodesic_angle_matches_scipy_and_quat_angle(q, q2, dtype):
    R1 = g.quat_to_rotmat(torch.tensor(q, dtype=dtype))
    R2 = g.quat_to_rotmat(torch.tensor(q2, dtype=dtype))
    ref = Rotation.from_quat(q[:, [1, 2, 3, 0]]).inv() * Rotation.from_quat(q2[:, [1, 2, 3, 0]])
    ref = ref.magnitude()
    tol = 1e-10 if dtype == torch.float64 else 2e-3  # float32: acos-like loss of precision
    np.testing.assert_allclose(g.geodesic_angle(R1, R2).double().numpy(), ref, atol=tol)
    qa = g.quat_angle(torch.tensor(q, dtype=dtype), torch.tensor(-q2, dtype=dtype))  # sign-free
    # 2·acos|⟨q1,q2⟩| (the official formula) loses ~1e-8 rad near 0 even in float64
    np.testing.assert_allclose(qa.double().numpy(), ref, atol=max(tol, 1e-7))


def test_geodesic_angle_small_angles_are_accurate_in_float32():
    axis = torch.tensor([0.3, -0.2, 0.9])
    axis = axis / axis.norm()
    for angle in (1e-5, 1e-3, 0.1):
        R = g.axis_angle_to_rotmat(axis * angle)
        got = g.geodesic_angle(torch.eye(3), R).item()
        assert abs(got - angle) < 1e-3 * angle + 1e-7


@pytest.mark.parametrize("angle", [0.0, 1e-8, 0.5, np.pi - 1e-8, np.pi])
def test_geodesic_angle_gradient_is_finite_at_0_and_pi(angle):
    axis = torch.tensor([0.2, 0.5, -0.8], dtype=torch.float64)
    axis = axis / axis.norm()
    R_gt = g.axis_angle_to_rotmat(axis * angle)
    r6d = g.rotmat_to_rot6d(torch.eye(3, dtype=torch.float64)).requires_grad_(True)
    g.geodesic_angle(g.rot6d_to_rotmat(r6d), R_gt).backward()
    assert torch.isfinite(r6d.grad).all()


def test_geodesic_angle_gradcheck_float64():
    r6d = torch.randn(4, 6, dtype=torch.float64, requires_grad=True)
    R_gt = g.quat_to_rotmat(torch.randn(4, 4, dtype=torch.float64))
    assert torch.autograd.gradcheck(lambda x: g.geodesic_angle(g.rot6d_to_rotmat(x), R_gt), (r6d,))


def test_ray_rotation_takes_z_onto_direction_minimally():
    d = torch.tensor([[0.3, -0.2, 1.0], [0.0, 0.0, 2.0], [-1.0, 0.5, 0.2]], dtype=torch.float64)
    R = g.ray_rotation(d)
    z = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    torch.testing.assert_close(R @ z, d / d.norm(dim=-1, keepdim=True))
    # minimal: the rotation angle equals the angle between z and d, axis ⟂ z (no roll)
    angle = torch.acos(d[:, 2] / d.norm(dim=-1))
    torch.testing.assert_close(g.geodesic_angle(torch.eye(3, dtype=torch.float64), R), angle)
    assert torch.allclose(
        g.rotmat_to_quat(R)[:, 3], torch.zeros(3, dtype=torch.float64), atol=1e-12
    )


@settings(max_examples=20, deadline=None)
@given(q=unit_quaternions())
def test_apparent_camera_round_trip(q):
    R = g.quat_to_rotmat(torch.tensor(q))
    t = torch.randn(len(q), 3, dtype=torch.float64)
    t[:, 2] = t[:, 2].abs() + 1
    R_app = g.camera_to_apparent(R, t)
    torch.testing.assert_close(g.apparent_to_camera(R_app, t), R)
    # the apparent rotation of a target on the optical axis is its camera rotation
    t_axis = torch.tensor([[0.0, 0.0, 5.0]], dtype=torch.float64).expand_as(t)
    torch.testing.assert_close(g.camera_to_apparent(R, t_axis), R)


def test_batched_over_leading_dims():
    q = torch.randn(2, 3, 5, 4, dtype=torch.float64)
    R = g.quat_to_rotmat(q)
    assert R.shape == (2, 3, 5, 3, 3)
    assert g.rotmat_to_quat(R).shape == (2, 3, 5, 4)
    assert g.rotmat_to_rot6d(R).shape == (2, 3, 5, 6)
    assert g.geodesic_angle(R, R).shape == (2, 3, 5)
