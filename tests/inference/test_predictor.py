"""The Python API end to end on synthetic images with a random-init tiny checkpoint."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from paidvit.data import Camera
from paidvit.errors import UserError
from paidvit.geometry import crop_from_box, project_points, quat_to_rotmat
from paidvit.inference import (
    POSE_OUTPUT_NAMES,
    Predictor,
    default_camera,
    estimate_poses,
    make_inputs,
    to_gray_float,
)

W, H = 1920, 1200
BOX = (800.0, 450.0, 1100.0, 700.0)


@pytest.fixture(scope="module")
def predictor(tiny_ckpt) -> Predictor:
    return Predictor.from_checkpoint(tiny_ckpt)


@pytest.fixture(scope="module")
def image() -> np.ndarray:
    gray = np.zeros((H, W), np.uint8)
    gray[460:690, 820:1080] = 200
    return gray


def _check_pose(result, predictor: Predictor, image: np.ndarray) -> None:
    """R is a rotation with quaternion q, and t re-projects onto the model's own (Ux, Uy)."""
    R, t = torch.from_numpy(result.R_cam_obj), torch.from_numpy(result.t_cam_obj)
    torch.testing.assert_close(R.T @ R, torch.eye(3, dtype=R.dtype), atol=1e-9, rtol=0)
    torch.testing.assert_close(quat_to_rotmat(torch.from_numpy(result.q_wxyz)), R)
    assert abs(np.linalg.norm(result.q_wxyz) - 1) < 1e-12 and result.q_wxyz[0] >= 0
    cam = default_camera()
    crop = torch.from_numpy(result.crop)
    with torch.no_grad():
        x = make_inputs([to_gray_float(image)], crop[None], predictor.spec)
        pose = predictor.model(x).pose[0].double()  # (9,)
    uv = project_points(t, cam.K, cam.dist)
    torch.testing.assert_close((uv - crop[:2]) / crop[2], pose[:2], atol=1e-6, rtol=0)
    assert t[2] > 0


def test_predict_with_a_box(predictor, image):
    result = predictor.predict(image, bbox=BOX)
    assert result.box_source == "user"
    np.testing.assert_allclose(result.box, BOX)
    want_crop = crop_from_box(torch.tensor(BOX, dtype=torch.float64), predictor.pad)
    np.testing.assert_allclose(result.crop, want_crop.numpy())
    assert predictor.pad == 1.2
    _check_pose(result, predictor, image)
    assert set(result.timings_ms) == {"decode", "pass2", "recovery", "total"}


def test_predict_without_a_box_localises_with_the_mask(predictor, image):
    result = predictor.predict(image)
    assert result.box_source == "mask"
    # The fixture's mask head calls every pixel target: the box is the whole image.
    np.testing.assert_allclose(result.box, [-0.5, -0.5, W - 0.5, H - 0.5])
    assert {"pass1", "mask_to_box", "pass2"} <= set(result.timings_ms)
    _check_pose(result, predictor, image)


def test_sigma_and_its_propagation_to_depth(predictor, image):
    result = predictor.predict(image, bbox=BOX)
    assert list(result.sigma) == list(POSE_OUTPUT_NAMES)
    assert all(s > 0 for s in result.sigma.values())
    # Z = Z_ref · exp(Uz) depends on Uz only, so σ_Z = Z · σ_Uz exactly (first order).
    Z = result.t_cam_obj[2]
    assert result.sigma_t_cam_obj_m[2] == pytest.approx(Z * result.sigma["Uz"], rel=1e-9)
    # The full propagation against autograd's Jacobian of the recovery.
    cam, crop = default_camera(), torch.from_numpy(result.crop)[None]
    with torch.no_grad():
        x = make_inputs([to_gray_float(image)], crop, predictor.spec)
        pose = predictor.model(x).pose.double()  # (1, 9)

    def t_of_U(U):
        return predictor.model.recover(torch.cat((U, pose[:, 3:]), -1), cam.K, cam.dist, crop)[1]

    J = torch.autograd.functional.jacobian(t_of_U, pose[:, :3])[0, :, 0]  # (3, 3)
    std_U = torch.tensor([result.sigma[k] for k in ("Ux", "Uy", "Uz")], dtype=torch.float64)
    want = torch.sqrt((J * std_U) ** 2 @ torch.ones(3, dtype=torch.float64))
    np.testing.assert_allclose(result.sigma_t_cam_obj_m, want.numpy(), rtol=1e-7)
    d = result.to_dict()
    assert d["sigma"] == result.sigma and len(d["sigma_t_cam_obj_m"]) == 3


def test_8_and_16_bit_rgb_inputs_give_the_same_pose(predictor, image):
    rgb16 = np.repeat((image.astype(np.uint16) * 257)[..., None], 3, axis=2)
    a = predictor.predict(image, bbox=BOX)
    b = predictor.predict(rgb16, bbox=BOX)
    np.testing.assert_allclose(a.t_cam_obj, b.t_cam_obj, rtol=1e-6)
    np.testing.assert_allclose(a.q_wxyz, b.q_wxyz, atol=1e-6)


def test_camera_must_match_the_image(predictor, tmp_path):
    small = np.zeros((200, 320), np.uint8)
    with pytest.raises(UserError, match="320x200 but the default SPEED\\+ camera.*--camera"):
        predictor.predict(small, bbox=(10, 10, 100, 100))
    with pytest.raises(UserError, match="not found"):
        predictor.predict(small, camera=tmp_path / "camera.json", bbox=(10, 10, 100, 100))
    cam = default_camera()
    K = cam.K.clone()
    K[:2] /= 6
    result = predictor.predict(
        small, camera=Camera(K, cam.dist, (320, 200)), bbox=(10, 10, 100, 90)
    )
    assert result.image_size == (320, 200)


@pytest.mark.parametrize(
    "box, message",
    [
        ((100, 100, 50, 200), "x1 < x2"),
        ((-50, 100, 200, 300), "outside"),
        ((100, 100, 2000, 300), "outside"),
        ((1, 2, 3), "4 finite numbers"),
        ((1, 2, float("nan"), 4), "4 finite numbers"),
    ],
)
def test_bad_boxes(predictor, image, box, message):
    with pytest.raises(UserError, match=message):
        predictor.predict(image, bbox=box)


def test_no_target_found(predictor, image):
    bias = predictor.model.mask_head.out.bias
    saved = bias.detach().clone()
    try:
        with torch.no_grad():
            bias.fill_(-20.0)  # nothing is target
        with pytest.raises(UserError, match="found no target.*--bbox"):
            predictor.predict(image)
    finally:
        with torch.no_grad():
            bias.copy_(saved)


def test_variant_without_mask_head_asks_for_a_box(g0_ckpt, image):
    predictor = Predictor.from_checkpoint(g0_ckpt)
    with pytest.raises(UserError, match="no mask head.*--bbox"):
        predictor.predict(image)
    result = predictor.predict(image, bbox=BOX)
    assert result.sigma is None and result.sigma_t_cam_obj_m is None
    _check_pose(result, predictor, image)


def test_batched_pass_2_matches_single_predictions(predictor, image):
    boxes = torch.tensor([BOX, (100.0, 100.0, 400.0, 300.0), (1500.0, 800.0, 1900.0, 1150.0)])
    cam = default_camera()
    grays = [to_gray_float(image)] * 3
    est = estimate_poses(predictor.model, grays, boxes, cam.K[None], cam.dist[None], predictor.spec)
    for b in range(3):
        single = predictor.predict(image, bbox=boxes[b].tolist())
        np.testing.assert_allclose(est.t_cam_obj[b].numpy(), single.t_cam_obj, rtol=1e-5)
        np.testing.assert_allclose(est.R_cam_obj[b].numpy(), single.R_cam_obj, atol=1e-5)
    assert est.pose_logvar.shape == (3, 9)
