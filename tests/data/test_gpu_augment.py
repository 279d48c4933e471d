"""The batched torch augmentation against the numpy path: pixels, targets, determinism.

Tolerance (documented in docs/data.md): with the same draws and the same noise fields,
every transform matches the numpy/OpenCV path to 1e-5 (float rounding; intensities in
[0, 1]); the JPEG simulation is libjpeg's integer arithmetic and matches exactly.
"""

from __future__ import annotations

from dataclasses import fields

import cv2
import numpy as np
import pytest
import torch
from scipy import stats

from paidvit.config import AugmentConfig, FPMConfig, TransformConfig
from paidvit.data import (
    ILLUM_TARGET_NAMES,
    PoseBatch,
    PoseView,
    build_loader,
    collate_pose_batch,
)
from paidvit.data.fpm import partner_pixels
from paidvit.data.gpu_augment import (
    PendingAugment,
    augment_images,
    motion_kernel_size,
    pack_view_augment,
    torch_noise_field,
)
from paidvit.data.photometric import (
    ORDER,
    apply_view_augment,
    draw_view_augment,
    noise_field,
    weak_augment_config,
)
from paidvit.data.torch_jpeg import jpeg_roundtrip

from .conftest import make_dataset

BOX = (10.0, 12.0, 50.0, 40.0)
RANGES = {
    "brightness": (-0.2, 0.3), "contrast": (0.6, 1.5), "gamma": (0.6, 1.6),
    "gauss_noise": (0.01, 0.08), "iso_noise": (0.1, 0.9), "blur": (0.3, 2.5),
    "motion_blur": (3, 11), "flare": (0.2, 0.9), "erase": (0.05, 0.25), "jpeg": (20, 95),
}  # fmt: skip
G3 = {"paired_views": True, "se2_view": True, "wide_crop_prob": 0.2}


def _views(batch: PoseBatch) -> dict[str, PoseView]:
    return {f.name: getattr(batch, f.name) for f in fields(batch)
            if isinstance(getattr(batch, f.name), PoseView)}  # fmt: skip


def _crops(n: int, size: int = 64) -> np.ndarray:
    """``(n, size, size)`` uint8 textured crops."""
    yy, xx = np.mgrid[0:size, 0:size]
    out = []
    for i in range(n):
        noise = np.random.default_rng(i).standard_normal((size, size))
        out.append(0.4 + 0.2 * np.sin(xx / (4 + i % 5)) * np.cos(yy / 7) + 0.05 * noise)
    return (np.clip(np.stack(out), 0, 1) * 255 + 0.5).astype(np.uint8)


def _only(name: str) -> AugmentConfig:
    off = {n: TransformConfig(0.0, 0.0, 0.0) for n in ORDER}
    off[name] = TransformConfig(1.0, *RANGES[name])
    return AugmentConfig(fpm=FPMConfig(p=0.0), **off)


def _both_paths(cfg: AugmentConfig, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """The numpy path and the torch path on the same crops with the same draws (and, for
    the torch path, the numpy path's noise fields)."""
    crops, size = _crops(n), 64
    partners = [np.random.default_rng(100 + i).uniform(0, 255, (30, 50)).astype(np.uint8)
                for i in range(n)]  # fmt: skip
    augs = [draw_view_augment(cfg, np.random.default_rng(i), BOX, (size, size)) for i in range(n)]
    ref = np.stack([
        apply_view_augment(c.astype(np.float32) / np.float32(255), a, lambda p=p: p, cfg.fpm.window)
        for c, a, p in zip(crops, augs, partners, strict=True)
    ])  # fmt: skip
    k = motion_kernel_size(cfg.motion_blur.high)
    packed = [pack_view_augment(a, k) for a in augs]
    pending = PendingAugment(*(torch.from_numpy(np.stack([p[key] for p in packed]))
                               for key in ("params", "noise_seeds", "motion_kernel")),
                             partner=torch.from_numpy(np.stack([partner_pixels(p, (size, size))
                                                                for p in partners])))  # fmt: skip

    def numpy_noise(seed: int, shape: tuple[int, int], device: torch.device) -> torch.Tensor:
        return torch.from_numpy(noise_field(seed, shape))

    got = augment_images(torch.from_numpy(crops), pending, cfg.fpm.window, noise=numpy_noise)
    return ref, got.numpy()


@pytest.mark.parametrize("name", ORDER)
def test_each_transform_matches_the_numpy_path(name: str) -> None:
    ref, got = _both_paths(_only(name))
    assert not np.allclose(ref, _crops(24) / 255.0, atol=1e-3), "the transform did something"
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-5)


def test_every_transform_and_fpm_together_match_the_numpy_path() -> None:
    cfg = AugmentConfig(fpm=FPMConfig(p=0.7))
    for config in (cfg, weak_augment_config(cfg)):
        ref, got = _both_paths(config, n=48)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-5)


@pytest.mark.parametrize("shape", [(224, 224), (37, 53)])
def test_jpeg_is_libjpeg_exactly(shape: tuple[int, int]) -> None:
    crops = np.random.default_rng(3).integers(0, 256, (4, *shape)).astype(np.uint8)
    crops[:2] = _crops(2, max(shape))[:, : shape[0], : shape[1]]  # smooth and noisy content
    for quality in (1, 20, 50, 75, 95, 100):
        q = torch.full((len(crops),), float(quality))
        got = jpeg_roundtrip(torch.from_numpy(crops), q).numpy()
        ref = np.stack([cv2.imdecode(cv2.imencode(".jpg", c, [cv2.IMWRITE_JPEG_QUALITY,
                                                              quality])[1], 0)
                        for c in crops]).astype(np.float32)  # fmt: skip
        np.testing.assert_array_equal(got, ref, err_msg=f"quality {quality}")


def test_torch_noise_fields_are_standard_normal_and_depend_only_on_the_seed() -> None:
    a = torch_noise_field(7, (200, 200), torch.device("cpu"))
    assert abs(float(a.mean())) < 0.02 and abs(float(a.std()) - 1) < 0.02
    assert torch.equal(a, torch_noise_field(7, (200, 200), torch.device("cpu")))
    assert abs(float((a * torch_noise_field(8, (200, 200), torch.device("cpu"))).mean())) < 0.02


def _device_batch(ds, indices: list[int], epoch: int = 0) -> PoseBatch:
    batch = collate_pose_batch([ds[(epoch, i)] for i in indices])
    return ds.device_augment()(batch)


def test_device_dataset_matches_the_worker_path_without_noise_and_jpeg(mini) -> None:
    """Everything but the noise fields and JPEG is drawn and applied identically."""
    off = TransformConfig(0.0, 0.0, 0.0)
    cfg = AugmentConfig(fpm=FPMConfig(p=0.8), gauss_noise=off, iso_noise=off, jpeg=off)
    cpu = make_dataset(mini, data=G3, augment=cfg, img_size=64, seed=5)
    device = make_dataset(mini, data=G3, augment=cfg, img_size=64, seed=5, augment_on_device=True)
    indices = list(range(len(cpu)))
    expected = collate_pose_batch([cpu[(2, i)] for i in indices])
    got = _device_batch(device, indices, epoch=2)
    for kind, view in _views(expected).items():
        other = _views(got)[kind]
        assert other.pending is None and other.image.shape == view.image.shape
        torch.testing.assert_close(other.image, view.image, rtol=0, atol=1e-4)
        for name in ("illum", "crop", "U", "r6d", "mask", "has_mask", "keypoints"):
            torch.testing.assert_close(getattr(other, name), getattr(view, name), rtol=0, atol=0)


def test_device_views_depend_only_on_seed_epoch_and_index(mini) -> None:
    """Whatever the batch (up to the float rounding of batched kernels), and bitwise for
    the same batches whatever the number of workers."""
    ds = make_dataset(mini, data=G3, img_size=64, seed=2, augment_on_device=True)
    whole = _device_batch(ds, list(range(8)), epoch=1)
    part = _device_batch(ds, [5, 3], epoch=1)
    for kind, view in _views(part).items():
        full = _views(whole)[kind]
        torch.testing.assert_close(view.image, full.image[[5, 3]], rtol=0, atol=1e-5)
        torch.testing.assert_close(view.illum, full.illum[[5, 3]], rtol=0, atol=0)
    other_epoch = _device_batch(ds, [5, 3], epoch=2)
    assert not torch.allclose(other_epoch.plain.image, part.plain.image)
    augment = ds.device_augment()
    loaders = [build_loader(ds, batch_size=4, shuffle=True, num_workers=w, seed=1) for w in (0, 2)]
    for loader in loaders:
        loader.set_epoch(1)
    for a, b in zip(*loaders, strict=True):
        for kind, view in _views(augment(a)).items():
            assert torch.equal(view.image, _views(augment(b))[kind].image), kind


def test_illumination_targets_have_the_same_distribution_on_both_paths(mini) -> None:
    """Two-sample KS test per target over independent draws (other seeds): 12 images × 25
    epochs × 3 views = 900 draws a path (the same-seed test above checks equality)."""
    draws = {}
    for seed, on_device in ((11, False), (12, True)):
        ds = make_dataset(mini, data=G3, img_size=16, seed=seed, augment_on_device=on_device,
                          mask_targets=False)  # fmt: skip
        samples = [ds[(e, i)] for e in range(25) for i in range(len(ds))]
        batch = collate_pose_batch(samples)
        draws[on_device] = torch.cat([v.illum for v in _views(batch).values()])
    assert draws[False].shape == (900, len(ILLUM_TARGET_NAMES))
    assert not torch.equal(draws[False], draws[True])  # independent draws
    for k, target in enumerate(ILLUM_TARGET_NAMES):
        result = stats.ks_2samp(draws[False][:, k].numpy(), draws[True][:, k].numpy(),
                                method="asymp")  # fmt: skip
        assert result.pvalue > 1e-3, (target, result)
