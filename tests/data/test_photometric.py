"""Photometric augmentation and FPM: recorded targets, neutral values, phase kept."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from paidvit.config import AugmentConfig, FPMConfig, TransformConfig
from paidvit.data import ILLUM_TARGET_NAMES, illum_targets, neutral_illum_targets
from paidvit.data.fpm import fourier_amplitude_mix, low_frequency_window
from paidvit.data.photometric import apply_photometric, augment_view, weak_augment_config

from .conftest import make_dataset

PHOTOMETRIC = [n for n in ILLUM_TARGET_NAMES if n != "fpm"]
BOX = (16.0, 20.0, 48.0, 44.0)


def _only(name: str, low: float, high: float | None = None) -> AugmentConfig:
    """Every transform off except ``name``, which always fires with strength in [low, high]."""
    off = {n: TransformConfig(0.0, 0.0, 0.0) for n in PHOTOMETRIC}
    off[name] = TransformConfig(1.0, low, low if high is None else high)
    return AugmentConfig(fpm=FPMConfig(p=0.0), **off)


def _image(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:64, 0:64]
    return (0.4 + 0.2 * np.sin(xx / 5) * np.cos(yy / 7) + 0.05 * rng.standard_normal((64, 64))
            ).astype(np.float32)  # fmt: skip


def test_targets_are_neutral_with_augmentation_off(mini) -> None:
    for augment in (AugmentConfig(enabled=False), AugmentConfig(fpm=FPMConfig(p=0.0), **{
            n: TransformConfig(0.0, 0.0, 0.0) for n in PHOTOMETRIC})):  # fmt: skip
        ds = make_dataset(mini, augment=augment, seed=4)
        sample = ds[3]
        for kind in ("plain", "weak", "rotated"):
            np.testing.assert_array_equal(sample[kind]["illum"].numpy(), neutral_illum_targets())
        torch.testing.assert_close(sample["plain"]["image"], sample["weak"]["image"])
    neutral = dict(zip(ILLUM_TARGET_NAMES, neutral_illum_targets(), strict=True))
    assert neutral["brightness"] == neutral["contrast"] == neutral["gamma"] == 0.5
    assert all(v == 0 for k, v in neutral.items() if k not in ("brightness", "contrast", "gamma"))


@pytest.mark.parametrize(
    ("name", "low", "high"),
    [("brightness", -0.2, 0.3), ("contrast", 0.6, 1.5), ("gamma", 0.6, 1.6),
     ("gauss_noise", 0.01, 0.08), ("iso_noise", 0.1, 0.9), ("blur", 0.5, 2.5),
     ("motion_blur", 3, 11), ("flare", 0.2, 0.9), ("erase", 0.05, 0.25),
     ("jpeg", 90, 20)],  # a stronger JPEG has a lower quality
)  # fmt: skip
def test_each_target_moves_with_its_parameter(name: str, low: float, high: float) -> None:
    k = ILLUM_TARGET_NAMES.index(name)
    targets, images = [], []
    for value in (low, high):
        image, applied = apply_photometric(
            _image(), BOX, _only(name, value), np.random.default_rng(1)
        )
        assert set(applied) == {name}
        assert applied[name] == pytest.approx(value)
        targets.append(illum_targets(applied))
        images.append(image)
        assert not np.allclose(image, _image()), name
    low_t, high_t = targets
    assert 0.0 <= low_t[k] < high_t[k] <= 1.0
    others = [i for i in range(len(ILLUM_TARGET_NAMES)) if i != k]
    np.testing.assert_array_equal(low_t[others], neutral_illum_targets()[others])


def test_target_values_follow_the_documented_scaling() -> None:
    applied = {"brightness": 0.2, "contrast": 2.0, "gamma": 0.5, "gauss_noise": 0.05,
               "blur": 1.5, "motion_blur": 9.0, "jpeg": 40.0, "fpm": 0.3}  # fmt: skip
    t = dict(zip(ILLUM_TARGET_NAMES, illum_targets(applied), strict=True))
    assert t["brightness"] == pytest.approx(0.7) and t["contrast"] == pytest.approx(1.0)
    assert t["gamma"] == pytest.approx(0.0) and t["gauss_noise"] == pytest.approx(0.5)
    assert t["blur"] == pytest.approx(0.5) and t["motion_blur"] == pytest.approx(0.6)
    assert t["jpeg"] == pytest.approx(0.6) and t["fpm"] == pytest.approx(0.3)
    assert illum_targets({"brightness": 3.0})[0] == 1.0  # clipped


def test_pixels_match_the_recorded_parameters() -> None:
    x = _image()
    bright, p = apply_photometric(x, BOX, _only("brightness", -0.1, 0.1), np.random.default_rng(3))
    np.testing.assert_allclose(bright, np.clip(x + p["brightness"], 0, 1), atol=1e-6)
    gamma, p = apply_photometric(x, BOX, _only("gamma", 0.7, 1.4), np.random.default_rng(3))
    np.testing.assert_allclose(gamma, np.clip(x, 0, 1) ** p["gamma"], atol=1e-5)
    erased, p = apply_photometric(x, BOX, _only("erase", 0.2), np.random.default_rng(3))
    changed = np.argwhere(erased != x)
    assert changed.min(0).tolist() >= [20, 16] and changed.max(0).tolist() <= [44, 48]
    assert 0.15 < len(changed) / (32 * 24) < 0.3  # about 20 % of the box
    flared, _ = apply_photometric(x, BOX, _only("flare", 0.8), np.random.default_rng(3))
    peak = np.unravel_index(np.argmax(flared - x), x.shape)
    assert 20 <= peak[0] <= 44 and 16 <= peak[1] <= 48  # the glint is inside the box


def test_stream_of_one_transform_does_not_depend_on_the_others() -> None:
    cfg = AugmentConfig()
    _, all_on = apply_photometric(_image(), BOX, cfg, np.random.default_rng(11))
    no_blur = replace(cfg, blur=TransformConfig(0.0, 0.3, 2.0))
    _, without = apply_photometric(_image(), BOX, no_blur, np.random.default_rng(11))
    assert {k: v for k, v in all_on.items() if k != "blur"} == without


def test_weak_view_is_milder() -> None:
    cfg = AugmentConfig()
    weak = weak_augment_config(cfg)
    assert weak.brightness == TransformConfig(0.25, -0.125, 0.125)
    assert weak.contrast == TransformConfig(0.25, 0.8, 1.2)
    assert weak.jpeg.low == pytest.approx(65.0) and weak.fpm.p == 0.25
    none = weak_augment_config(replace(cfg, weak_scale=0.0))
    rng = np.random.default_rng(0)
    image, applied = apply_photometric(_image(), BOX, none, rng)
    assert applied == {} and np.array_equal(image, np.clip(_image(), 0, 1))


def test_fpm_keeps_the_phase_and_mixes_the_low_amplitudes() -> None:
    x, other = _image(0), (np.random.default_rng(5).uniform(0, 255, (40, 70))).astype(np.uint8)
    lam, window = 0.4, 0.1
    mixed = fourier_amplitude_mix(x, other, lam, window)
    assert 0 < mixed.min() and mixed.max() < 1  # nothing clipped: the phase is exactly kept
    fx, fm = np.fft.rfft2(x), np.fft.rfft2(mixed)
    strong = np.abs(fx) > 1e-3
    np.testing.assert_allclose(np.angle(fm[strong] * np.conj(fx[strong])), 0.0, atol=1e-4)
    rows, cols = low_frequency_window(x.shape, window)
    inside = np.zeros(fx.shape, bool)
    inside[np.ix_(rows, cols)] = True
    np.testing.assert_allclose(np.abs(fm[~inside]), np.abs(fx[~inside]), rtol=1e-4, atol=1e-4)
    assert not np.allclose(np.abs(fm[inside]), np.abs(fx[inside]), rtol=1e-3)
    np.testing.assert_allclose(fourier_amplitude_mix(x, other, 0.0, window), x, atol=1e-5)


def test_fpm_lambda_is_the_recorded_target() -> None:
    cfg = replace(_only("brightness", 0.0), fpm=FPMConfig(p=1.0, lambda_max=0.6, window=0.1))
    partner = np.full((30, 50), 200, np.uint8)
    image, illum = augment_view(_image(), BOX, cfg, np.random.default_rng(2), lambda: partner)
    lam = illum[ILLUM_TARGET_NAMES.index("fpm")]
    assert 0 < lam <= 0.6
    expected = fourier_amplitude_mix(_image(), partner, float(lam), 0.1)
    np.testing.assert_allclose(image, expected, atol=1e-6)
    assert image.mean() > _image().mean() + 0.1 * lam  # the bright partner's DC is mixed in


def test_dataset_weak_view_differs_only_in_pixels_and_targets(mini) -> None:
    cfg = AugmentConfig(fpm=FPMConfig(p=1.0), brightness=TransformConfig(1.0, 0.1, 0.2))
    sample = make_dataset(mini, augment=cfg, seed=9)[1]
    plain, weak = sample["plain"], sample["weak"]
    b = ILLUM_TARGET_NAMES.index("brightness")
    assert plain["illum"][b] != weak["illum"][b]  # full and weak draws differ
    assert plain["illum"][ILLUM_TARGET_NAMES.index("fpm")] > 0  # the plain view: full aug
    for key in ("crop", "U", "r6d", "mask", "R_cam_obj", "t_cam_obj"):
        torch.testing.assert_close(plain[key], weak[key], rtol=0, atol=0)
