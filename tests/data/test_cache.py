"""Crop cache: the same targets as the raw files, pixels within interpolation tolerance."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from paidvit.cli import main
from paidvit.config import AugmentConfig
from paidvit.data import build_crop_cache, open_speedplus
from paidvit.errors import UserError

from .conftest import make_dataset

G3_WIDE = {"paired_views": True, "se2_view": True, "wide_crop_prob": 0.25}


@pytest.fixture(scope="module")
def cache_dir(speedplus_mini: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cache")
    build_crop_cache(speedplus_mini, out, splits=["train", "validation"], size=320)
    return out


@pytest.mark.parametrize(("train", "augment"), [(True, True), (True, False), (False, False)])
def test_cache_gives_the_raw_targets(mini, cache_dir: Path, train: bool, augment: bool) -> None:
    """Targets (illumination included) are identical; without photometric augmentation
    (which amplifies small differences, e.g. gamma, JPEG) the images differ by the
    cache's extra bilinear resampling only, which smooths the sensor noise: per view
    mean |Δ| < 3 and 99th percentile < 40 grey levels of 255 (cache side 2.5 × input);
    the mask targets agree on ≥ 97 % of their pixels."""
    split = "train" if train else "validation"
    kw = dict(data=G3_WIDE, augment=AugmentConfig(enabled=augment), seed=4, train=train)
    raw, cached = make_dataset(mini, split, **kw), make_dataset(mini, split, cache=cache_dir, **kw)
    for i in range(len(raw)):
        a, b = raw[i], cached[i]
        for kind in ("plain", "weak", "rotated"):
            if a[kind] is None:
                assert b[kind] is None
                continue
            va, vb = a[kind], b[kind]
            for key in ("crop", "K", "dist", "R_cam_obj", "t_cam_obj", "U", "r6d", "illum",
                        "keypoints", "has_mask"):  # fmt: skip
                torch.testing.assert_close(va[key], vb[key], rtol=0, atol=0)
            assert (va["mask"] == vb["mask"]).float().mean() >= 0.97
            if not augment:
                diff = (va["image"] - vb["image"]).abs().flatten() * 0.25 * 255  # grey levels
                assert diff.mean() < 3 and diff.quantile(0.99) < 40, (i, kind, diff.mean())


def test_stale_or_missing_cache_is_refused(mini, cache_dir: Path, broken_copy: Path) -> None:
    with pytest.raises(UserError, match="no cached split 'lightbox'"):
        make_dataset(mini, "lightbox", cache=cache_dir)
    labels = broken_copy / "synthetic" / "train.json"
    entries = json.loads(labels.read_text())
    entries[0]["r_Vo2To_vbs_true"][2] += 1.0
    labels.write_text(json.dumps(entries))
    with pytest.raises(UserError, match="img000001.jpg: cached label differs.*stale"):
        make_dataset(open_speedplus(broken_copy), cache=cache_dir)
    with pytest.raises(UserError, match="not a crop cache"):
        make_dataset(mini, cache=broken_copy)


def test_cli_cache(mini, tmp_path: Path, capsys) -> None:
    out = tmp_path / "c"
    assert main(["data", "cache", str(mini.root), "--out", str(out), "--splits", "sunlamp",
                 "--size", "64"]) == 0  # fmt: skip
    meta = json.loads((out / "meta.json").read_text())
    assert meta["splits"] == {"sunlamp": 6} and meta["size"] == 64
    assert str(out) in capsys.readouterr().out


@pytest.mark.parametrize("region", [True, False])
def test_the_caches_raw_fallback_follows_data_region_decode(mini, cache_dir: Path, region):
    """Views a cached region does not cover are decoded from the JPEG, with the config's
    ``data.region_decode`` like the raw source."""
    ds = make_dataset(mini, cache=cache_dir, data={"region_decode": region})
    assert ds.source.raw.region_decode is region
    assert make_dataset(mini, data={"region_decode": region}).source.region_decode is region
