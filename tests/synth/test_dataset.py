"""The generated dataset: SPEED+ layout, reader round trip, determinism, domain statistics."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from paidvit import geometry
from paidvit.data.speedplus import open_speedplus
from paidvit.synth import generate_dataset, image_rngs, speedplus_camera

from ..conftest import SPEEDPLUS_MINI_COUNTS, SPEEDPLUS_MINI_SIZE

EXPECTED_FILES = (
    "camera.json",
    "synthetic/train.json",
    "synthetic/validation.json",
    "lightbox/test.json",
    "sunlamp/test.json",
)


def test_layout_is_exactly_speedplus(speedplus_mini):
    for name in EXPECTED_FILES:
        assert (speedplus_mini / name).is_file(), name
    train = json.loads((speedplus_mini / "synthetic/train.json").read_text())
    val = json.loads((speedplus_mini / "synthetic/validation.json").read_text())
    lightbox = json.loads((speedplus_mini / "lightbox/test.json").read_text())
    assert [e["filename"] for e in train] == [f"img{i:06d}.jpg" for i in range(1, 13)]
    assert [e["filename"] for e in val] == [f"img{i:06d}.jpg" for i in range(13, 19)]
    assert lightbox[0]["filename"] == "img000001.jpg"  # names repeat across domains
    assert set(train[0]) == {"filename", "q_vbs2tango_true", "r_Vo2To_vbs_true"}
    n_images = len(list((speedplus_mini / "synthetic/images").glob("*.jpg")))
    n_masks = len(list((speedplus_mini / "synthetic/masks").glob("*.png")))
    assert n_images == n_masks == 18
    camera = json.loads((speedplus_mini / "camera.json").read_text())
    keys = {"Nu", "Nv", "ppx", "ppy", "fx", "fy", "ccx", "ccy", "cameraMatrix", "distCoeffs"}
    assert set(camera) == keys


def test_round_trip_through_the_speedplus_reader(speedplus_mini):
    root = open_speedplus(speedplus_mini)
    cam = speedplus_camera(SPEEDPLUS_MINI_SIZE)
    assert root.camera.image_size == SPEEDPLUS_MINI_SIZE
    np.testing.assert_array_equal(root.camera.K.numpy(), cam.K)
    np.testing.assert_array_equal(root.camera.dist.numpy(), cam.dist)
    splits = ("synthetic/train", "synthetic/validation", "lightbox", "sunlamp")
    counts = dict(zip(splits, SPEEDPLUS_MINI_COUNTS.values(), strict=True))
    for split, n in counts.items():
        records = root.split(split)
        assert len(records) == n
        for r in records:
            image = cv2.imread(str(r.image_path), cv2.IMREAD_UNCHANGED)
            assert image.shape == SPEEDPLUS_MINI_SIZE[::-1] and image.dtype == np.uint8
            assert r.mask_path is not None and r.mask_path.is_file()
            assert abs(np.linalg.norm(r.q_wxyz) - 1) < 1e-12 and r.t_cam_obj_m[2] > 0


def test_labels_are_the_poses_that_were_rendered(speedplus_mini):
    """Re-sampling the pose of an image from its own RNG reproduces its label exactly."""
    from paidvit.synth import UniformPoseSampler

    cam = speedplus_camera(SPEEDPLUS_MINI_SIZE)
    records = open_speedplus(speedplus_mini).split("lightbox")
    for i, record in enumerate(records):
        pose_rng, _ = image_rngs(0, "lightbox", i)
        R, t = UniformPoseSampler().sample(pose_rng, cam)
        R_label, t_label = geometry.speedplus_label_to_pose(
            torch.tensor(record.q_wxyz, dtype=torch.float64),
            torch.tensor(record.t_cam_obj_m, dtype=torch.float64),
        )
        np.testing.assert_allclose(R_label.numpy(), R, atol=1e-12)
        np.testing.assert_allclose(t_label.numpy(), t, atol=0)


def _tree_bytes(root):
    files = sorted(p for p in root.rglob("*") if p.is_file())
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in files}


def test_output_is_byte_identical_whatever_the_worker_count(tmp_path):
    kwargs = dict(
        n_train=3, n_val=2, n_lightbox=3, n_sunlamp=3, size=(160, 100), seed=11, progress=False
    )
    one = generate_dataset(tmp_path / "w1", workers=1, **kwargs)
    two = generate_dataset(tmp_path / "w2", workers=2, **kwargs)
    assert one.workers == 1 and two.workers == 2
    a, b = _tree_bytes(tmp_path / "w1"), _tree_bytes(tmp_path / "w2")
    assert a.keys() == b.keys() and len(a) == 1 + 4 + 2 * 11 + 1  # + paidvit-manifest.json
    assert [k for k in a if a[k] != b[k]] == []
    assert one.domain_stats == two.domain_stats


def test_another_seed_gives_other_images(tmp_path):
    kwargs = dict(n_train=2, n_val=0, n_lightbox=0, n_sunlamp=0, size=(160, 100), progress=False)
    generate_dataset(tmp_path / "a", seed=1, **kwargs)
    generate_dataset(tmp_path / "b", seed=2, **kwargs)
    img = "synthetic/images/img000001.jpg"
    assert (tmp_path / "a" / img).read_bytes() != (tmp_path / "b" / img).read_bytes()


@pytest.fixture(scope="module")
def domain_stats(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth-stats")
    summary = generate_dataset(
        root,
        n_train=24,
        n_val=0,
        n_lightbox=24,
        n_sunlamp=24,
        size=(240, 150),
        seed=5,
        progress=False,
    )
    return summary.domain_stats


def test_domain_statistics_differ_in_the_documented_direction(domain_stats):
    syn, box, lamp = (domain_stats[d] for d in ("synthetic", "lightbox", "sunlamp"))
    # sunlamp: saturated highlights, hard shadows and a narrow beam, dark background
    assert lamp.saturated_fraction > 2 * max(syn.saturated_fraction, box.saturated_fraction)
    assert lamp.shadowed_fraction > 2 * max(syn.shadowed_fraction, box.shadowed_fraction)
    assert lamp.keypoints_seen < min(syn.keypoints_seen, box.keypoints_seen)
    # lightbox: diffuse light boxes, raised black level, nothing saturated, low contrast
    assert box.saturated_fraction < 1e-3
    assert box.mean_intensity > max(syn.mean_intensity, lamp.mean_intensity)
    assert box.contrast < 0.75 * min(syn.contrast, lamp.contrast)
    # the target stays findable everywhere (sunlamp: much of the body in deep shadow)
    for stats in (syn, box, lamp):
        assert stats.contrast > 0.2 and stats.keypoints_visible >= 8
        assert stats.keypoints_seen >= (0.15 if stats is lamp else 0.6) * stats.keypoints_visible


def test_image_counts_follow_their_definitions():
    from paidvit.synth import image_counts

    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (50, 70), dtype=np.uint8)
    mask = np.where(rng.random((50, 70)) < 0.3, 255, 0).astype(np.uint8)
    unlit = rng.integers(0, 256, (50, 70), dtype=np.uint8)
    c = image_counts(image, mask, unlit)
    assert c.pixels == 3500 and c.intensity_sum == int(image.astype(np.int64).sum())
    assert c.saturated == int((image >= 250).sum()) and c.foreground == int((mask >= 128).sum())
    assert c.shadowed == int(((mask >= 128) & (unlit >= 128)).sum())


def test_contrast_and_seen_keypoints_follow_their_definitions():
    from paidvit.synth import image_counts
    from paidvit.synth.stats import DomainStats

    image = np.full((100, 160), 20, np.uint8)
    mask = np.zeros_like(image)
    mask[30:70, 50:110] = 255
    image[30:70, 50:80] = 180  # the left half of the target is lit, the right half dark
    unlit = np.zeros_like(image)
    uv = np.array([[50.0, 30.0], [109.0, 30.0], [50.0, 69.0], [109.0, 69.0], [150.0, 90.0]])
    visible = np.array([True, True, True, True, False])
    c = image_counts(image, mask, unlit, uv, visible)
    assert c.keypoints_visible == 4 and c.keypoints_seen == 2  # the two lit corners
    stats = DomainStats.from_counts([c])
    fg = (180 * 30 + 20 * 30) / 60
    assert stats.contrast == pytest.approx((fg - 20) / (fg + 20))
    assert stats.keypoints_visible == 4 and stats.keypoints_seen == 2
