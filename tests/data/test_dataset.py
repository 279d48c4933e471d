"""Samples: exact targets for every view, labels that follow the pixels, determinism."""

from __future__ import annotations

import itertools
import shutil

import cv2
import numpy as np
import pytest
import torch

from paidvit.config import AugmentConfig
from paidvit.constants import TANGO_KEYPOINTS_M
from paidvit.data import ILLUM_TARGET_NAMES, PoseDataset, open_speedplus
from paidvit.data.images import ImageSource, read_gray, reduction_for, warp
from paidvit.data.photometric import neutral_illum_targets
from paidvit.data.views import points_in_input
from paidvit.geometry import (
    crop_to_input_affine,
    geodesic_angle,
    project_points,
    recover_pose,
    se2_rotate_pose,
    speedplus_label_to_pose,
)

from .conftest import MEAN, STD, make_dataset

PHOTOMETRIC = [name for name in ILLUM_TARGET_NAMES if name != "fpm"]
ALL_GEOMETRY = {"wide_crop_prob": 0.3, "paired_views": True, "se2_view": True}
KEYPOINTS = torch.tensor(TANGO_KEYPOINTS_M, dtype=torch.float64)


def _f64(view: dict) -> dict:
    return {k: v.double() for k, v in view.items() if v.is_floating_point()}


def _label_pose(record) -> tuple[torch.Tensor, torch.Tensor]:
    q = torch.tensor(record.q_wxyz, dtype=torch.float64)
    return speedplus_label_to_pose(q, torch.tensor(record.t_cam_obj_m, dtype=torch.float64))


@pytest.mark.parametrize("rotation_target", ["apparent", "camera"])
def test_targets_recover_the_label_pose_for_every_view(mini, rotation_target: str) -> None:
    ds = make_dataset(mini, data=ALL_GEOMETRY, seed=3, rotation_target=rotation_target,
                      depth_ref_m=0.7)  # fmt: skip
    kinds = set()
    for i in range(len(ds)):
        sample = ds[i]
        R_label, t_label = _label_pose(ds.records[i])
        theta = torch.tensor(sample["theta_rad"], dtype=torch.float64)
        expected = {"plain": (R_label, t_label), "weak": (R_label, t_label),
                    "rotated": se2_rotate_pose(R_label, t_label, theta)}  # fmt: skip
        for kind, (R_exp, t_exp) in expected.items():
            v = _f64(sample[kind])
            R, t = recover_pose(
                v["U"], v["r6d"], v["K"], v["dist"], v["crop"], 0.7, rotation_target
            )
            assert torch.linalg.norm(t - t_exp) < 1e-5 * torch.linalg.norm(t_exp)
            assert geodesic_angle(R, R_exp) < 1e-5
            torch.testing.assert_close(v["t_cam_obj"], t_exp, atol=1e-5, rtol=1e-6)
            kinds.add((kind, bool(v["crop"][2] >= max(mini.camera.image_size))))
    assert ("plain", True) in kinds and ("plain", False) in kinds  # wide and box crops both seen


def _visible(record, camera) -> np.ndarray:
    """Which keypoints ``(11,)`` project inside the original image (2 px margin)."""
    R, t = _label_pose(record)
    uv = project_points(KEYPOINTS @ R.T + t, camera.K, camera.dist)
    w, h = camera.image_size
    return ((uv >= 2).all(1) & (uv[:, 0] <= w - 3) & (uv[:, 1] <= h - 3)).numpy()


def test_keypoints_from_targets_fall_on_the_mask_and_pixels(mini) -> None:
    """The 8 body keypoints recovered from the targets lie on the mask target (within 2
    mask pixels: the area-averaged 32×32 mask erodes sharp corners; the antennas are too
    thin to survive it), and the mask target covers the lit pixels of the image."""
    ds = make_dataset(mini, data=ALL_GEOMETRY, augment=AugmentConfig(enabled=False), seed=5)
    scale = ds.mask_size / ds.img_size
    near, brighter = [], []
    for i in range(len(ds)):
        sample = ds[i]
        visible = _visible(ds.records[i], mini.camera)
        for kind in ("plain", "rotated"):
            v = _f64(sample[kind])
            R, t = recover_pose(v["U"], v["r6d"], v["K"], v["dist"], v["crop"])
            uv = points_in_input(KEYPOINTS, R, t, v["K"], v["dist"], v["crop"], ds.img_size)
            torch.testing.assert_close(uv, v["keypoints"], atol=1e-3, rtol=0)
            mask = sample[kind]["mask"][0].numpy().astype(np.uint8)
            to_mask = cv2.distanceTransform(1 - mask, cv2.DIST_L2, 5)
            m_uv = np.round((uv.numpy() + 0.5) * scale - 0.5).astype(int)
            inside = ((m_uv >= 0) & (m_uv < ds.mask_size)).all(1) & visible
            inside[8:] = False  # antenna tips
            near.extend(to_mask[m_uv[inside, 1], m_uv[inside, 0]] <= 2.0)
            image = sample[kind]["image"][0]
            fg = torch.nn.functional.interpolate(sample[kind]["mask"][None], ds.img_size)[0, 0]
            if 20 < fg.sum() < fg.numel() - 20:
                brighter.append(bool(image[fg > 0].mean() > image[fg == 0].mean()))
    assert len(near) > 120 and np.mean(near) > 0.98, (np.sum(near), len(near))
    assert len(brighter) > 15 and np.mean(brighter) > 0.9  # lit target on black space


def test_test_mode_crop_is_the_padded_mask_box(mini) -> None:
    ds = make_dataset(mini, "validation", train=False, data={"pad": 1.3})
    for i in range(len(ds)):
        sample = ds[i]
        assert sample["weak"] is None and sample["rotated"] is None
        mask = cv2.imread(str(ds.records[i].mask_path), cv2.IMREAD_GRAYSCALE) >= 128
        x, y, w, h = cv2.boundingRect(mask.astype(np.uint8))
        cx, cy, s = sample["plain"]["crop"].tolist()
        assert cx == pytest.approx(x + w / 2 - 0.5, abs=1e-3)
        assert cy == pytest.approx(y + h / 2 - 0.5, abs=1e-3)
        assert s == pytest.approx(1.3 * max(w, h), rel=1e-5)
        np.testing.assert_array_equal(sample["plain"]["illum"].numpy(), neutral_illum_targets())
        assert sample["plain"]["image"].shape == (3, 128, 128)
        assert sample["plain"]["mask"].shape == (1, 32, 32)


def test_wide_crop_covers_the_whole_image(mini) -> None:
    ds = make_dataset(mini, data={"wide_crop_prob": 1.0, "se2_view": False})
    w, h = mini.camera.image_size
    for i in range(3):
        crop = ds[i]["plain"]["crop"].tolist()
        assert crop == pytest.approx([(w - 1) / 2, (h - 1) / 2, max(w, h)])


def test_loose_crops_are_wide_and_off_centre_and_change_no_other_draw(mini) -> None:
    loose = {"loose_crop_prob": 1.0, "loose_pad_max": 3.0, "loose_shift": 0.5}
    ds = make_dataset(mini, data={**loose, "se2_view": True})
    tight = make_dataset(mini, data={"se2_view": True})
    pads = []
    for i in range(len(ds)):
        sample, other = ds[i], tight[i]
        mask = cv2.imread(str(ds.records[i].mask_path), cv2.IMREAD_GRAYSCALE) >= 128
        x, y, w, h = cv2.boundingRect(mask.astype(np.uint8))
        cx, cy, s = sample["plain"]["crop"].tolist()
        b = max(w, h)
        pads.append(s / b)
        assert 1.5 - 1e-6 <= s / b <= 3.0 + 1e-6  # [train_pad_max, loose_pad_max]
        assert abs(cx - (x + w / 2 - 0.5)) <= 0.5 * b + 1e-6
        assert abs(cy - (y + h / 2 - 0.5)) <= 0.5 * b + 1e-6
        assert sample["theta_rad"] == other["theta_rad"]  # the loose numbers come last
        for view in ("plain", "weak", "rotated"):
            np.testing.assert_array_equal(sample[view]["illum"], other[view]["illum"])
    assert max(pads) > 1.6  # really looser than the tight crops' 1.5


def test_reduced_decoding_keeps_targets_and_image_content(mini) -> None:
    kwargs = dict(img_size=32, data={"se2_view": False, "paired_views": False},
                  augment=AugmentConfig(enabled=False), seed=2)  # fmt: skip
    full = make_dataset(mini, **{**kwargs, "data": {**kwargs["data"], "reduced_decode": False}})
    reduced = make_dataset(mini, **kwargs)
    reductions = []
    for i in range(len(full)):
        a, b = full[i]["plain"], reduced[i]["plain"]
        reductions.append(reduction_for(float(a["crop"][2]), 32))
        for key in ("crop", "U", "r6d", "mask", "keypoints"):
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=0)
        # Full decoding point-samples the sensor noise, reduced decoding averages it:
        # compare the content at a quarter of the resolution.
        low = [
            cv2.resize(v["image"][0].numpy(), (8, 8), interpolation=cv2.INTER_AREA) for v in (a, b)
        ]
        assert np.abs(low[0] - low[1]).mean() * 0.25 < 3 / 255, i
    assert max(reductions) >= 4  # the test does exercise reduced decoding


@pytest.mark.parametrize("reduced", [True, False])
def test_region_decoding_gives_every_view_the_same_pixels(mini, reduced: bool) -> None:
    """Decoding only where the warps read (``data.region_decode``) changes no pixel of any
    view: plain, weak and SE(2), whole-image crops and crops that leave the image."""
    data = {**ALL_GEOMETRY, "wide_crop_prob": 0.2, "jitter_shift": 0.6,
            "reduced_decode": reduced}  # fmt: skip
    region = make_dataset(mini, img_size=48, data=data, seed=3)
    whole = make_dataset(mini, img_size=48, data={**data, "region_decode": False}, seed=3)
    origins = []
    decode = region.source.decode
    region.source.decode = lambda *a: origins.append((src := decode(*a)).origin) or src
    for epoch, i in itertools.product(range(3), range(len(region))):
        a, b = region[(epoch, i)], whole[(epoch, i)]
        for view in ("plain", "weak", "rotated"):
            torch.testing.assert_close(a[view]["image"], b[view]["image"], rtol=0, atol=0)
    regions = [o for o in origins if o != (0, 0)]
    assert len(regions) > len(origins) // 2  # most samples really decoded a region


@pytest.mark.parametrize("reduction", [2, 4, 8])
def test_reduced_decode_affine_matches_area_downscaling(mini, reduction: int) -> None:
    """``IMREAD_REDUCED_GRAYSCALE_r`` with :func:`resize_affine` (1/r) sees the same pixels
    as an INTER_AREA downscale of the full decode; half an output pixel off does not."""
    record = mini.split("train")[0]
    full, reduced = read_gray(record.image_path, 1), read_gray(record.image_path, reduction)
    h, w = reduced.pixels.shape
    area = ImageSource(cv2.resize(full.pixels, (w, h), interpolation=cv2.INTER_AREA),
                       reduced.from_image)  # fmt: skip
    crop = torch.tensor([150.0, 95.0, 4.0 * w / 3], dtype=torch.float64)
    A = crop_to_input_affine(crop, w // 2)
    errors = [
        np.abs(warp(reduced, A, w // 2).astype(float) - warp(area, A2, w // 2)).mean()
        for A2 in (A, A + torch.tensor([[0, 0, 0.5], [0, 0, 0.5]], dtype=torch.float64))
    ]
    assert errors[0] < 0.5 and errors[1] > 4 * errors[0], errors


def test_same_seed_epoch_index_give_the_same_sample(mini) -> None:
    a, b = (
        make_dataset(mini, data=ALL_GEOMETRY, seed=7),
        make_dataset(mini, data=ALL_GEOMETRY, seed=7),
    )
    s1, s2 = a[(3, 4)], b[(3, 4)]
    for kind in ("plain", "weak", "rotated"):
        for key, value in s1[kind].items():
            torch.testing.assert_close(value, s2[kind][key], rtol=0, atol=0)
    b.set_epoch(3)
    torch.testing.assert_close(b[4]["weak"]["image"], s1["weak"]["image"], rtol=0, atol=0)
    other_epoch, other_seed = a[(4, 4)], make_dataset(mini, data=ALL_GEOMETRY, seed=8)[(3, 4)]
    for other in (other_epoch, other_seed):
        assert not torch.equal(other["plain"]["crop"], s1["plain"]["crop"])


def test_no_masks_gives_keypoint_boxes_and_no_mask_target(broken_copy) -> None:
    shutil.rmtree(broken_copy / "synthetic" / "masks")
    root = open_speedplus(broken_copy)
    ds = make_dataset(root, "validation", train=False)
    sample = ds[0]["plain"]
    assert not sample["has_mask"] and sample["mask"].sum() == 0
    uv = sample["keypoints"]
    assert (uv.min(0).values > -1).all() and (uv.max(0).values < 128).all()  # pad 1.2 frames them


def test_photometric_off_keeps_geometry_of_photometric_on(mini) -> None:
    on = make_dataset(mini, data=ALL_GEOMETRY, seed=1)
    off = make_dataset(mini, data=ALL_GEOMETRY, seed=1, augment=AugmentConfig(enabled=False))
    for kind in ("plain", "weak", "rotated"):
        a, b = on[2][kind], off[2][kind]
        torch.testing.assert_close(a["crop"], b["crop"], rtol=0, atol=0)
        torch.testing.assert_close(a["mask"], b["mask"], rtol=0, atol=0)


def _augmentation_stats(ds, kinds: tuple[str, ...], epochs: int) -> dict[str, tuple]:
    """Per view kind: mean and variance of the number of photometric transforms fired
    (FPM not counted: it is a G3 addition) and the mean |target − neutral|, over
    ``epochs`` passes of the dataset."""
    photometric = [i for i, n in enumerate(ILLUM_TARGET_NAMES) if n != "fpm"]
    neutral = neutral_illum_targets()[photometric]
    fired: dict[str, list[float]] = {kind: [] for kind in kinds}
    deviation: dict[str, list[float]] = {kind: [] for kind in kinds}
    for epoch in range(epochs):
        for index in range(len(ds)):
            sample = ds[epoch, index]
            for kind in kinds:
                illum = sample[kind]["illum"].numpy()[photometric]
                fired[kind].append(float(np.sum(illum != neutral)))
                deviation[kind].append(float(np.mean(np.abs(illum - neutral))))
    return {k: (np.mean(fired[k]), np.var(fired[k]), np.mean(deviation[k])) for k in kinds}


def _stage_dataset(root, stage: str, seed: int):
    from paidvit.config import load_config

    cfg = load_config(f"configs/{stage}.yaml")
    return PoseDataset(root.split("train"), root.camera, data_cfg=cfg.data,
                       augment_cfg=cfg.augment, img_size=64, patch_size=16, mean=MEAN,
                       std=STD, train=True, seed=seed)  # fmt: skip


def test_training_leaves_out_only_the_rotated_views_mask(mini) -> None:
    g3 = {"paired_views": True, "se2_view": True}
    full = make_dataset(mini, data=g3)
    lean = make_dataset(mini, data=g3, rotated_mask=False)
    for i in range(3):
        a, b = full[(1, i)], lean[(1, i)]
        assert bool(a["rotated"]["has_mask"]) and a["rotated"]["mask"].sum() > 0
        assert not bool(b["rotated"]["has_mask"]) and b["rotated"]["mask"].sum() == 0
        for view in ("plain", "weak", "rotated"):
            for key, value in a[view].items():
                if view == "rotated" and key in ("mask", "has_mask"):
                    continue
                torch.testing.assert_close(b[view][key], value, rtol=0, atol=0, msg=key)


def test_g2_and_g3_supervised_views_draw_the_same_augmentation(mini) -> None:
    epochs = 20  # 240 samples a stage: a standard error of about 0.08 transforms
    g2 = _stage_dataset(mini, "g2", seed=1)
    g3 = _stage_dataset(mini, "g3", seed=2)  # other draws: a test of distributions
    n = epochs * len(g2)
    (m2, v2, d2) = _augmentation_stats(g2, ("plain",), epochs)["plain"]
    g3_stats = _augmentation_stats(g3, ("plain", "weak", "rotated"), epochs)
    (m3, v3, d3), (weak, v_weak, d_weak) = g3_stats["plain"], g3_stats["weak"]
    expected = sum(getattr(AugmentConfig(), name).p for name in PHOTOMETRIC)  # 2.8
    assert abs(m2 - m3) < 4 * np.sqrt((v2 + v3) / n), (m2, m3)
    for mean, var, _ in ((m2, v2, d2), g3_stats["plain"], g3_stats["rotated"]):
        assert abs(mean - expected) < 4 * np.sqrt(var / n), (mean, expected)  # full augment
    assert abs(d2 - d3) < 0.25 * d2  # the strengths too (mean |target − neutral|)
    # the weak teacher is milder, by far more than the sampling error (the test's power)
    assert m3 - weak > 8 * np.sqrt((v3 + v_weak) / n) and d_weak < 0.7 * d3


def test_the_training_dataset_builds_no_rotated_mask(mini) -> None:
    from paidvit.config import load_config
    from paidvit.train.data_setup import _dataset

    cfg = load_config("configs/g3.yaml", ["model.backbone.img_size=64"])
    ds = _dataset(cfg, mini, mini.split("train"), 16, None, train=True)
    sample = ds[0]
    assert bool(sample["plain"]["has_mask"]) and not bool(sample["rotated"]["has_mask"])
