"""Rendered images, masks and labels agree through the distortion model of camera.json."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from paidvit import geometry
from paidvit.constants import TANGO_KEYPOINTS_M
from paidvit.data.speedplus import open_speedplus
from paidvit.errors import UserError
from paidvit.synth import DOMAIN_NAMES, TangoRenderer, UniformPoseSampler, gl_scene

SPLITS = ("synthetic/train", "synthetic/validation", "lightbox", "sunlamp")
MASK_TOLERANCE_PX = 2.0


def _keypoints_px(root, record) -> np.ndarray:
    """(11, 2) keypoints projected with the label pose through camera.json's distortion."""
    R, t = geometry.speedplus_label_to_pose(
        torch.tensor(record.q_wxyz, dtype=torch.float64),
        torch.tensor(record.t_cam_obj_m, dtype=torch.float64),
    )
    x_cam = torch.tensor(TANGO_KEYPOINTS_M, dtype=torch.float64) @ R.T + t
    return geometry.project_points(x_cam, root.camera.K, root.camera.dist).numpy()


def _records(speedplus_mini):
    root = open_speedplus(speedplus_mini)
    for split in SPLITS:
        for record in root.split(split):
            mask = cv2.imread(str(record.mask_path), cv2.IMREAD_GRAYSCALE)
            yield root, record, mask >= 128


def _inside(uv: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    h, w = shape
    return (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)


def test_every_visible_keypoint_lies_on_the_mask(speedplus_mini):
    worst, checked = 0.0, 0
    for root, record, mask in _records(speedplus_mini):
        uv = _keypoints_px(root, record)
        ys, xs = np.nonzero(mask)
        fg = np.stack((xs, ys), axis=1).astype(np.float64)
        for p in uv[_inside(uv, mask.shape)]:
            d = np.sqrt(((fg - p) ** 2).sum(axis=1).min())
            worst = max(worst, d)
            checked += 1
            where = f"{record.domain}/{record.filename}"
            assert d <= MASK_TOLERANCE_PX, f"{where}: keypoint {p} is {d:.2f} px off the mask"
    assert checked >= 30 * 9  # every image has at least 9 keypoints in view


def test_box_of_the_mask_contains_the_projected_keypoints(speedplus_mini):
    for root, record, mask in _records(speedplus_mini):
        uv = _keypoints_px(root, record)
        uv = uv[_inside(uv, mask.shape)]
        ys, xs = np.nonzero(mask)
        box = geometry.box_from_points(torch.tensor(np.stack((xs, ys), 1), dtype=torch.float64))
        x1, y1, x2, y2 = box.tolist()
        slack = MASK_TOLERANCE_PX  # sharp corners lose up to ~1.5 px to pixel coverage
        assert np.all(uv[:, 0] >= x1 - slack) and np.all(uv[:, 0] <= x2 + slack), record.filename
        assert np.all(uv[:, 1] >= y1 - slack) and np.all(uv[:, 1] <= y2 + slack), record.filename


def test_masks_are_silhouettes_not_the_whole_image(speedplus_mini):
    for _, record, mask in _records(speedplus_mini):
        frac = mask.mean()
        assert 0.0005 < frac < 0.9, f"{record.filename}: mask covers {frac:.3%}"


@pytest.mark.parametrize("domain", DOMAIN_NAMES)
def test_renderer_is_a_pure_function_of_pose_and_rng(domain):
    renderer = TangoRenderer((160, 100), domain=domain)
    R, t = UniformPoseSampler().sample(np.random.default_rng(3), renderer.camera)
    image, mask = renderer.render(R, t, np.random.default_rng(5))
    other = TangoRenderer((160, 100), domain=domain)  # shares the GL scene
    other.render(R @ R, t * 1.3, np.random.default_rng(6))  # leaves no state behind
    again, mask_again = other.render(R, t, np.random.default_rng(5))
    assert image.shape == mask.shape == (100, 160) and image.dtype == mask.dtype == np.uint8
    assert set(np.unique(mask)) <= {0, 255} and mask.any()
    np.testing.assert_array_equal(image, again)
    np.testing.assert_array_equal(mask, mask_again)


def test_antennas_stay_in_the_mask_far_away():
    """Rods are thinner than a pixel at 10 m and 320 px; the mask keeps the antenna tips."""
    renderer = TangoRenderer((320, 200), domain="synthetic")
    cam = renderer.camera
    for seed in range(4):
        sampler = UniformPoseSampler(distance_m=(9.5, 10.0))
        R, t = sampler.sample(np.random.default_rng(seed), cam)
        _, mask = renderer.render(R, t, np.random.default_rng(seed))
        tips = cam.project(np.asarray(TANGO_KEYPOINTS_M[8:]) @ R.T + t)
        dist = cv2.distanceTransform((mask == 0).astype(np.uint8), cv2.DIST_L2, 5)
        for u, v in tips[_inside(tips, mask.shape)]:
            assert dist[int(round(v)), int(round(u))] <= MASK_TOLERANCE_PX


def test_missing_egl_is_one_clear_user_error(monkeypatch):
    import moderngl

    def no_egl(*args, **kwargs):
        raise Exception("libEGL.so: cannot open shared object file\nmore detail")

    monkeypatch.setattr(moderngl, "create_standalone_context", no_egl)
    with pytest.raises(UserError) as info:
        gl_scene.create_gl_context()
    message = str(info.value)
    assert "\n" not in message and "libegl1" in message and "libEGL.so" in message


def test_unknown_domain_is_a_user_error():
    with pytest.raises(UserError, match="unknown synthetic domain"):
        TangoRenderer((160, 100), domain="moonlight")


@pytest.mark.parametrize("domain", ["lightbox", "sunlamp"])
def test_working_only_around_the_spacecraft_changes_nothing(domain, monkeypatch):
    """On a black background the region-of-interest path gives the full-frame bytes."""
    roi_renderer = TangoRenderer((320, 200), domain=domain)
    full = TangoRenderer((320, 200), domain=domain)
    w, h = full._scene.remap.render_size
    monkeypatch.setattr(full, "spacecraft_roi", lambda R, t: (slice(0, 200), slice(0, 320)))
    monkeypatch.setattr(full, "spacecraft_render_roi", lambda R, t: (0, 0, w, h))
    sampler = UniformPoseSampler()
    for seed in range(6):  # alternating renderers also checks the stale-buffer clean-up
        R, t = sampler.sample(np.random.default_rng(seed), full.camera)
        rows, cols = roi_renderer.spacecraft_roi(R, t)
        assert (rows.stop - rows.start) * (cols.stop - cols.start) < 200 * 320
        a = roi_renderer.render_detailed(R, t, np.random.default_rng(seed))
        b = full.render_detailed(R, t, np.random.default_rng(seed))
        for x, y in zip(a[:3], b[:3], strict=True):
            np.testing.assert_array_equal(x, y)
