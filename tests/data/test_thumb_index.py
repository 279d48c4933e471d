"""The thumbnail index: FPM partners without a second JPEG decode; staleness, bad files."""

from __future__ import annotations

import json
import logging
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from paidvit.cli import main
from paidvit.config import AugmentConfig, Config, FPMConfig
from paidvit.data import open_speedplus
from paidvit.data.fpm import PARTNER_REDUCTION
from paidvit.data.images import read_gray
from paidvit.data.thumb_index import (
    ThumbIndex,
    ensure_thumb_index,
    open_thumb_indexes,
    thumb_folder_in_cache,
    thumb_folder_in_root,
    write_thumb_index,
)
from paidvit.errors import UserError
from paidvit.train.data_setup import _thumb_index

from .conftest import make_dataset

G3 = {"paired_views": True, "se2_view": True, "wide_crop_prob": 0.3}
ALWAYS_FPM = AugmentConfig(fpm=FPMConfig(p=1.0))


@pytest.fixture
def indexed(broken_copy: Path) -> Path:
    """A private copy of the mini root with the train split's thumbnails beside its labels."""
    root = open_speedplus(broken_copy)
    write_thumb_index(root.split("train"), thumb_folder_in_root(root, "train"),
                      root.camera.image_size, progress=False)  # fmt: skip
    return broken_copy


def test_thumbnails_are_the_partner_decodes(indexed: Path) -> None:
    root = open_speedplus(indexed)
    (index,) = open_thumb_indexes(root, "train")
    for r in root.split("train"):
        expected = read_gray(r.image_path, PARTNER_REDUCTION).pixels
        np.testing.assert_array_equal(index.thumb(r.image_path), expected)
    assert index.thumb(Path("not-indexed.jpg")) is None


@pytest.mark.parametrize("on_device", [True, False])
def test_samples_with_the_index_equal_samples_without_it(indexed: Path, on_device: bool) -> None:
    root = open_speedplus(indexed)
    (index,) = open_thumb_indexes(root, "train")
    kwargs = {"data": G3, "augment": ALWAYS_FPM, "img_size": 64, "seed": 2,
              "augment_on_device": on_device}  # fmt: skip
    decoded, from_index = (
        make_dataset(root, **kwargs),
        make_dataset(root, thumb_index=index, **kwargs),
    )
    calls = []
    saved = from_index.source.partner
    from_index.source.partner = lambda record: calls.append(record) or saved(record)
    for epoch, i in [(0, 0), (0, 5), (1, 3), (2, 11)]:
        a, b = decoded[(epoch, i)], from_index[(epoch, i)]
        for kind in ("plain", "weak", "rotated"):
            assert a[kind].keys() == b[kind].keys()
            for name in a[kind]:
                assert torch.equal(a[kind][name].nan_to_num(), b[kind][name].nan_to_num()), name
    assert calls  # FPM fired and its partner came from the index


def test_a_changed_image_makes_the_index_stale_and_training_rebuilds_it(indexed: Path) -> None:
    root = open_speedplus(indexed)
    records = root.split("train")
    (in_root,) = open_thumb_indexes(root, "train")
    os.utime(records[4].image_path, ns=(1, 1))  # a modification time the index cannot have
    assert in_root.stale(records) == [records[4]]
    rebuilt = ensure_thumb_index(root, "train", records, workers=2)
    assert rebuilt.folder == thumb_folder_in_cache(root, "train")
    assert not rebuilt.stale(records)
    assert ensure_thumb_index(root, "train", records).folder == rebuilt.folder  # reused


def test_a_corrupt_index_is_refused_in_one_line_and_rebuilt(indexed: Path, caplog) -> None:
    root = open_speedplus(indexed)
    folder = thumb_folder_in_root(root, "train")
    meta = json.loads((folder / "index.json").read_text())
    (folder / "index.json").write_text(json.dumps({**meta, "files": None}))
    with pytest.raises(ValueError, match=r"malformed index\.json") as info:
        ThumbIndex(folder)
    assert "\n" not in str(info.value)
    (folder / "index.json").write_text("{not json")
    with caplog.at_level(logging.WARNING):
        assert open_thumb_indexes(root, "train") == []
    (line,) = [r.getMessage() for r in caplog.records]
    assert "unusable thumbnail index" in line and "\n" not in line
    records = root.split("train")
    assert not ensure_thumb_index(root, "train", records).stale(records)  # built afresh


def test_a_replaced_array_is_refused(indexed: Path) -> None:
    folder = thumb_folder_in_root(open_speedplus(indexed), "train")
    data = (folder / "thumbs.npy").read_bytes()
    (folder / "thumbs.npy").write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(ValueError, match="thumbs.npy is not the one index.json"):
        ThumbIndex(folder)


def test_a_damaged_image_is_left_out_and_refused_when_it_is_a_partner(
    indexed: Path, tmp_path: Path, caplog
) -> None:
    root = open_speedplus(indexed)
    records = root.split("train")
    damaged = records[7].image_path
    damaged.write_bytes(damaged.read_bytes()[:-300])
    with caplog.at_level(logging.WARNING):
        index = ThumbIndex(write_thumb_index(records, tmp_path / "t", root.camera.image_size,
                                             progress=False))  # fmt: skip
    assert index.thumb(damaged) is None and index.thumb(records[6].image_path) is not None
    assert "1 image(s) left out" in caplog.text and damaged.name in caplog.text
    ds = make_dataset(root, data=G3, augment=ALWAYS_FPM, img_size=64, thumb_index=index)
    with pytest.raises(UserError, match=damaged.name):
        ds.source.partner(records[7])


def test_cli_check_writes_the_thumbnails(broken_copy: Path, capsys) -> None:
    assert main(["data", "check", str(broken_copy), "--splits", "train", "--write-thumbs"]) == 0
    out = capsys.readouterr().out
    root = open_speedplus(broken_copy)
    folder = thumb_folder_in_root(root, "train")
    assert f"thumbnail index: {folder} (12 images)" in out and "mask index" not in out
    assert not ThumbIndex(folder).stale(root.split("train"))


def test_training_builds_it_only_where_fpm_takes_raw_training_images(broken_copy: Path) -> None:
    root = open_speedplus(broken_copy)
    records = root.split("train")
    cfg = Config()
    folder = _thumb_index(cfg, root, "synthetic/train", records)
    assert folder == str(thumb_folder_in_cache(root, "synthetic/train"))
    fpm = cfg.augment.fpm
    without = [
        replace(cfg, data=replace(cfg.data, thumb_index=False)),
        replace(cfg, data=replace(cfg.data, cache=str(broken_copy))),  # the cache has its own
        replace(cfg, augment=replace(cfg.augment, enabled=False)),
        replace(cfg, augment=replace(cfg.augment, fpm=replace(fpm, p=0.0))),
        replace(cfg, augment=replace(cfg.augment, fpm=replace(fpm, extra_dir=str(broken_copy)))),
    ]
    for other in without:
        assert _thumb_index(other, root, "synthetic/train", records) is None
