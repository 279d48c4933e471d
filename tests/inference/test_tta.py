"""Test-time rotation ensembles (``--tta K``, :mod:`paidvit.inference.tta`)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from paidvit.data import Camera
from paidvit.errors import UserError
from paidvit.geometry import (
    encode_pose,
    rot6d_to_rotmat,
    rotmat_chordal_mean,
    rotz,
    se2_rotate_crop,
    se2_rotate_pose,
)
from paidvit.inference import InputSpec, Predictor, check_tta, estimate_poses, make_inputs
from paidvit.inference.tta import (
    combine_members,
    rotate_about_centre,
    rotated_inputs,
    tta_angles,
)

N = 256
"""Side of the square test image; the principal point is its centre, fx = fy."""
CAMERA = Camera(
    K=torch.tensor([[300.0, 0.0, (N - 1) / 2], [0.0, 300.0, (N - 1) / 2], [0.0, 0.0, 1.0]],
                   dtype=torch.float64),
    dist=torch.zeros(5, dtype=torch.float64),
    image_size=(N, N),
)  # fmt: skip
BOX = (40.0, 150.0, 95.0, 200.0)
"""An off-centre box (its crop is not on the principal point), 55 px × 50 px."""


@pytest.fixture(scope="module")
def image() -> np.ndarray:
    """A smooth, asymmetric grey image (float32 in [0, 1])."""
    v, u = np.mgrid[0:N, 0:N].astype(np.float32) / N
    return (0.5 + 0.25 * np.sin(7 * u + 3 * v**2) * np.cos(5 * v - 2 * u)).astype(np.float32)


def _turn_image(gray: np.ndarray) -> np.ndarray:
    """The image of the camera rolled by +90° about the optical axis: with the principal
    point at the centre of a square image and fx = fy, the roll ``K Rz(90°) K⁻¹`` moves
    pixel ``(u, v)`` to ``(N − 1 − v, u)``, a clockwise quarter turn on screen."""
    return np.ascontiguousarray(np.rot90(gray, k=-1))


def _turn_box(box: tuple[float, ...]) -> tuple[float, ...]:
    x1, y1, x2, y2 = box
    return (N - 1 - y2, x1, N - 1 - y1, x2)


def test_chordal_mean_hand_computed_case():
    """{I, Rz(90°), Rz(90°)}: the mean's xy block is (√5/3)·R(atan 2), so the rotation
    nearest to it (the chordal L2 mean) is Rz(atan 2) = Rz(63.43°), not the 60° of the
    arithmetic mean of the angles."""
    quarter = torch.tensor(math.pi / 2, dtype=torch.float64)
    R = torch.stack((torch.eye(3, dtype=torch.float64), rotz(quarter), rotz(quarter)))
    want = rotz(torch.tensor(math.atan(2.0), dtype=torch.float64))
    torch.testing.assert_close(rotmat_chordal_mean(R), want, atol=1e-12, rtol=0)


def test_chordal_mean_is_a_rotation_and_left_equivariant():
    torch.manual_seed(0)
    R = rot6d_to_rotmat(torch.randn(5, 4, 6, dtype=torch.float64))  # (5, 4, 3, 3)
    Q = rotmat_chordal_mean(R)
    eye = torch.eye(3, dtype=torch.float64).expand(5, 3, 3)
    torch.testing.assert_close(Q.transpose(-1, -2) @ Q, eye, atol=1e-12, rtol=0)
    torch.testing.assert_close(torch.linalg.det(Q), torch.ones(5, dtype=torch.float64))
    G = rot6d_to_rotmat(torch.randn(5, 6, dtype=torch.float64))[:, None]
    torch.testing.assert_close(rotmat_chordal_mean(G @ R), G[:, 0] @ Q, atol=1e-12, rtol=0)
    # It minimises Σ‖Q − R_i‖²: no nearby rotation does better.
    cost = lambda Q: (Q[:, None] - R).square().sum(dim=(-1, -2, -3))  # noqa: E731
    for _ in range(20):
        nudge = rot6d_to_rotmat(torch.eye(3, 2, dtype=torch.float64).T.reshape(6)
                                + 0.05 * torch.randn(5, 6, dtype=torch.float64))  # fmt: skip
        assert (cost(nudge @ Q) >= cost(Q) - 1e-12).all()


def test_a_turned_crop_is_the_rolled_views_crop(image):
    """Turning the crop input by 90° (``torch.rot90`` as the ensemble does) gives exactly
    the input of the rolled camera's image at :func:`se2_rotate_crop`: the direction of
    the turn and the crop-centre map agree with the training's SE(2) views."""
    spec = InputSpec(64, (0.5,) * 3, (0.25,) * 3)
    crop = torch.tensor([[67.5, 175.0, 66.0]], dtype=torch.float64)  # side 66: no reduction
    quarter = torch.tensor(math.pi / 2, dtype=torch.float64)
    turned_crop = se2_rotate_crop(CAMERA.K, crop, quarter)
    x = make_inputs([image], crop, spec)
    x_rolled = make_inputs([_turn_image(image)], turned_crop, spec)
    members = rotated_inputs(x, 4, torch.zeros(3))
    torch.testing.assert_close(members[1:2], x_rolled, atol=2e-5, rtol=0)
    assert not torch.allclose(members[0:1], x_rolled, atol=1e-2)


def test_bilinear_turn_agrees_with_the_exact_quarter_turn():
    x = torch.rand(2, 3, 16, 16)
    turned = rotate_about_centre(x, math.pi / 2, torch.zeros(3))
    torch.testing.assert_close(turned, torch.rot90(x, 1, dims=(-1, -2)), atol=1e-5, rtol=0)
    # The corners of a 45° turn come from outside the crop: they show the fill value.
    fill = torch.tensor([-1.0, -2.0, -3.0])
    corner = rotate_about_centre(x, math.pi / 4, fill)[:, :, 0, 0]
    torch.testing.assert_close(corner, fill.expand(2, 3))


@pytest.mark.parametrize("k", [2, 3, 4, 8])
def test_members_of_an_exact_model_combine_to_the_truth(tiny_ckpt, k):
    """If every member predicts the exact pose of its rolled view (what SE(2) consistency
    trains for), mapping back and averaging returns the true pose, and equal isotropic
    member variances stay as they are (no spread)."""
    model = Predictor.from_checkpoint(tiny_ckpt).model
    torch.manual_seed(1)
    B = 3
    R = rot6d_to_rotmat(torch.randn(B, 6, dtype=torch.float64))
    t = torch.tensor([[0.3, -0.2, 6.0], [-1.0, 0.4, 9.0], [0.1, 0.1, 4.0]], dtype=torch.float64)
    K = CAMERA.K.expand(B, 3, 3)
    dist = torch.tensor([-0.2, 0.1, 0.0, 0.0, 0.0], dtype=torch.float64).expand(B, 5)
    crops = torch.tensor([[60.0, 170.0, 70.0], [128.0, 100.0, 90.0], [200.0, 40.0, 50.0]],
                         dtype=torch.float64)  # fmt: skip
    theta = tta_angles(k).expand(B, k)
    R_j, t_j = se2_rotate_pose(R[:, None], t[:, None], theta)
    crops_j = se2_rotate_crop(K[:, None], crops[:, None].expand(B, k, 3), theta)
    encode = {"depth_ref_m": model.depth_ref_m, "rotation_target": model.rotation_target}
    U, r6d = encode_pose(R_j, t_j, K[:, None], dist[:, None], crops_j, **encode)
    pose = torch.cat((U, r6d), dim=-1).flatten(0, 1)  # (B·k, 9), image-major
    logvar = torch.full_like(pose, -3.0)
    combined = combine_members(model, pose, logvar, K, dist, crops)
    torch.testing.assert_close(combined.R_cam_obj, R, atol=1e-9, rtol=0)
    torch.testing.assert_close(combined.t_cam_obj, t, atol=1e-9, rtol=0)
    U0, r6d0 = encode_pose(R, t, K, dist, crops, **encode)
    torch.testing.assert_close(combined.pose, torch.cat((U0, r6d0), dim=-1), atol=1e-9, rtol=0)
    torch.testing.assert_close(combined.pose_logvar, torch.full_like(U0[:, :1], -3.0).expand(B, 9),
                               atol=1e-9, rtol=0)  # fmt: skip


def test_tta_1_is_the_plain_path_to_the_bit(tiny_ckpt, image):
    predictor = Predictor.from_checkpoint(tiny_ckpt)
    spec, model = predictor.spec, predictor.model
    boxes = torch.tensor([BOX], dtype=torch.float64)
    est = estimate_poses(model, [image], boxes, CAMERA.K[None], None, spec, tta=1)
    with torch.no_grad():
        out = model(make_inputs([image], est.crops, spec), with_mask=False, with_aux=False)
    R, t = model.recover(out.pose.double(), CAMERA.K[None], None, est.crops)
    assert torch.equal(est.pose, out.pose.double()) and torch.equal(est.R_cam_obj, R)
    assert torch.equal(est.t_cam_obj, t)
    assert torch.equal(est.pose_logvar, out.pose_logvar.double())
    plain = predictor.predict(image, CAMERA, BOX)
    one = Predictor.from_checkpoint(tiny_ckpt, tta=1).predict(image, CAMERA, BOX)
    assert np.array_equal(plain.q_wxyz, one.q_wxyz) and np.array_equal(
        plain.t_cam_obj, one.t_cam_obj
    )
    assert plain.sigma == one.sigma and one.tta == 1


def test_tta_4_is_equivariant_to_a_quarter_turn_for_any_model(tiny_ckpt, image):
    """Rolling the camera by 90° (the image turned a quarter, its box with it) turns the
    TTA-4 pose by exactly Rz(90°), for ANY model, even this random one: the 4 members of
    the turned image are the members of the original, shifted by one (the quarter turns
    form a group), each mapped back by its own angle. Mapped back into the original
    view, the prediction is invariant to turning the input crop by 90°. A model trained
    with SE(2) consistency is near-equivariant already; the plain path of a random model
    is not (checked, so the test can fail)."""
    quarter = torch.tensor(math.pi / 2, dtype=torch.float64)
    results = {}
    for k in (1, 4):
        predictor = Predictor.from_checkpoint(tiny_ckpt, tta=k)
        base = predictor.predict(image, CAMERA, BOX)
        turned = predictor.predict(_turn_image(image), CAMERA, _turn_box(BOX))
        R0, t0 = torch.from_numpy(base.R_cam_obj), torch.from_numpy(base.t_cam_obj)
        R1, t1 = se2_rotate_pose(torch.from_numpy(turned.R_cam_obj),
                                 torch.from_numpy(turned.t_cam_obj), -quarter)  # fmt: skip
        results[k] = (R0, t0, R1, t1)
        assert base.tta == k
    R0, t0, R1, t1 = results[4]
    torch.testing.assert_close(R1, R0, atol=1e-5, rtol=0)
    torch.testing.assert_close(t1, t0, atol=1e-5 * float(t0.norm()), rtol=0)
    R0, _, R1, _ = results[1]
    assert (R1 - R0).abs().max() > 1e-3


def test_nll_sigma_includes_the_spread(tiny_ckpt, image):
    plain = Predictor.from_checkpoint(tiny_ckpt).predict(image, CAMERA, BOX)
    four = Predictor.from_checkpoint(tiny_ckpt, tta=4).predict(image, CAMERA, BOX)
    assert four.tta == 4 and set(four.sigma) == set(plain.sigma)
    assert all(np.isfinite(s) and s > 0 for s in four.sigma.values())
    assert four.to_dict()["tta"] == 4


@pytest.mark.parametrize("k", [0, -1, 65, 2.5, True, "4"])
def test_bad_ensemble_size_is_one_line(k):
    with pytest.raises(UserError, match=r"--tta must be"):
        check_tta(k)
