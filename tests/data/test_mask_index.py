"""The mask index: exact boxes, hulls and mask pixels without decoding PNGs; staleness."""

from __future__ import annotations

import logging
import os
import shutil
from dataclasses import fields
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from paidvit.cli import main
from paidvit.data import PoseView, collate_pose_batch, mask_index, open_speedplus
from paidvit.data.images import mask_outline, read_mask
from paidvit.data.mask_index import (
    MaskEntry,
    MaskIndex,
    encode_mask,
    ensure_mask_index,
    index_folder_in_cache,
    index_folder_in_root,
    open_mask_indexes,
    write_mask_index,
)
from paidvit.errors import UserError

from .conftest import make_dataset

G3 = {"paired_views": True, "se2_view": True, "wide_crop_prob": 0.3}


@pytest.fixture
def indexed(broken_copy: Path) -> Path:
    """A private copy of the mini root with the train split's index beside its labels."""
    root = open_speedplus(broken_copy)
    write_mask_index(root.split("train"), index_folder_in_root(root, "train"), progress=False)
    return broken_copy


def test_encoding_gives_back_the_mask_its_hull_and_box() -> None:
    rng = np.random.default_rng(0)
    for trial in range(20):
        mask = np.zeros((50, 70), np.uint8)
        for _ in range(3):
            x, y = rng.integers(0, 60), rng.integers(0, 40)
            mask[y : y + rng.integers(1, 12), x : x + rng.integers(1, 15)] = 255
        if trial == 0:
            mask[:] = 255  # foreground from the first pixel on
        bbox, hull, runs = encode_mask(mask)
        np.testing.assert_array_equal(hull, mask_outline(mask))
        entry = MaskEntry(bbox, hull.astype(np.float64), runs)
        np.testing.assert_array_equal(entry.corners(), mask_outline(mask, hull=False))
        source = entry.box_source()
        x0, y0, w, h = bbox
        np.testing.assert_array_equal(source.pixels, mask[y0 : y0 + h, x0 : x0 + w])
        assert source.from_image.tolist() == [[1, 0, -x0], [0, 1, -y0]]
    bbox, hull, runs = encode_mask(np.zeros((5, 5), np.uint8))
    assert bbox[2] == 0 and len(hull) == 0 and len(runs) == 0


def test_index_entries_match_the_decoded_masks(indexed: Path) -> None:
    root = open_speedplus(indexed)
    (index,) = open_mask_indexes(root, "train")
    for record in root.split("train"):
        mask = read_mask(record.mask_path)
        entry = index.entry(record.mask_path)
        np.testing.assert_array_equal(entry.hull, mask_outline(mask))
        x0, y0, w, h = entry.bbox
        np.testing.assert_array_equal(entry.box_source().pixels, mask[y0 : y0 + h, x0 : x0 + w])
    assert not index.stale(root.split("train"))


@pytest.mark.parametrize("train", [True, False])
def test_samples_from_the_index_equal_samples_from_the_pngs(indexed: Path, train: bool) -> None:
    root = open_speedplus(indexed)
    split = "train" if train else "validation"
    records = root.split(split)
    index = ensure_mask_index(root, split, records)
    kwargs = {"data": G3, "img_size": 64, "seed": 4, "train": train}
    decoded = make_dataset(root, split, **kwargs)
    from_index = make_dataset(root, split, mask_index=index, **kwargs)
    for epoch in range(3):
        a = collate_pose_batch([decoded[(epoch, i)] for i in range(len(records))])
        b = collate_pose_batch([from_index[(epoch, i)] for i in range(len(records))])
        for f in fields(a):
            va, vb = getattr(a, f.name), getattr(b, f.name)
            if isinstance(va, PoseView):
                for name in ("image", "crop", "U", "r6d", "mask", "has_mask", "illum"):
                    assert torch.equal(getattr(va, name), getattr(vb, name)), (f.name, name)


def test_without_mask_targets_the_crop_still_comes_from_the_mask(indexed: Path) -> None:
    root = open_speedplus(indexed)
    index = ensure_mask_index(root, "train", root.split("train"))
    full = make_dataset(root, data=G3, img_size=64, seed=1, mask_index=index)
    boxes_only = make_dataset(root, data=G3, img_size=64, seed=1, mask_index=index,
                              mask_targets=False)  # fmt: skip
    a, b = full[(0, 2)], boxes_only[(0, 2)]
    assert torch.equal(a["plain"]["crop"], b["plain"]["crop"])
    assert bool(a["plain"]["has_mask"]) and not bool(b["plain"]["has_mask"])
    assert a["plain"]["mask"].sum() > 0 and b["plain"]["mask"].sum() == 0


def test_a_changed_mask_makes_the_index_stale_and_training_rebuilds_it(indexed: Path) -> None:
    root = open_speedplus(indexed)
    records = root.split("train")
    in_root = open_mask_indexes(root, "train")[0]
    changed = records[3].mask_path
    mask = read_mask(changed)
    mask[: mask.shape[0] // 2] = 0
    cv2.imwrite(str(changed), mask)
    os.utime(changed, ns=(1, 1))  # a modification time the index cannot have
    assert in_root.stale(records) == [records[3]]
    rebuilt = ensure_mask_index(root, "train", records)
    assert rebuilt.folder == index_folder_in_cache(root, "train")
    np.testing.assert_array_equal(rebuilt.entry(changed).hull, mask_outline(read_mask(changed)))
    assert ensure_mask_index(root, "train", records).folder == rebuilt.folder  # reused


def test_unusable_or_unwritable_indexes_fall_back_to_the_pngs(
    indexed: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog
) -> None:
    root = open_speedplus(indexed)
    (index_folder_in_root(root, "train") / "index.json").write_text("{not json")
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))  # the cache cannot be created
    with caplog.at_level(logging.WARNING):
        assert open_mask_indexes(root, "train") == []
        assert ensure_mask_index(root, "train", root.split("train")) is None
    assert "unusable mask index" in caplog.text and "decoded from PNG" in caplog.text
    assert ensure_mask_index(root, "train", []) is None  # no masks: no index


def test_cli_check_writes_the_indexes(broken_copy: Path, capsys) -> None:
    assert main(["data", "check", str(broken_copy), "--write-index"]) == 0
    out = capsys.readouterr().out
    root = open_speedplus(broken_copy)
    for split in root.available_splits():
        folder = index_folder_in_root(root, split)
        assert f"mask index: {folder}" in out
        index = MaskIndex(folder)
        assert not index.stale(root.split(split))


def test_a_damaged_mask_is_left_out_and_refused_when_its_sample_loads(
    indexed: Path, tmp_path: Path, caplog
) -> None:
    root = open_speedplus(indexed)
    records = root.split("train")
    damaged = records[5].mask_path
    damaged.write_bytes(damaged.read_bytes()[:-20])  # no IEND chunk
    with caplog.at_level(logging.WARNING):
        index = MaskIndex(write_mask_index(records, tmp_path / "index", progress=False))
    assert index.entry(damaged) is None and index.entry(records[4].mask_path) is not None
    assert "1 mask(s) left out" in caplog.text and damaged.name in caplog.text
    ds = make_dataset(root, data=G3, img_size=64, mask_index=index)
    with pytest.raises(UserError, match=f"{damaged.name}.*train entry 5"):
        ds[5]


def test_an_interrupted_rewrite_leaves_no_index_that_mixes_two_writes(
    indexed: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog
) -> None:
    """A rewrite killed after replacing some arrays (before index.json): the old index.json
    no longer matches them, so the index is refused (and rebuilt), never read mixed."""
    root = open_speedplus(indexed)
    records = root.split("train")
    folder = write_mask_index(records, tmp_path / "index", progress=False)
    saved = mask_index._save_array

    def dies_after_bbox(path: Path, array: np.ndarray):
        if path.name == "hull_start.npy":
            raise KeyboardInterrupt  # the writer is stopped here
        return saved(path, array[::-1].copy() if path.name == "bbox.npy" else array)

    monkeypatch.setattr(mask_index, "_save_array", dies_after_bbox)
    with pytest.raises(KeyboardInterrupt):
        write_mask_index(records, folder, progress=False)
    with pytest.raises(ValueError, match="bbox.npy is not the one index.json"):
        MaskIndex(folder)
    assert not [p for p in folder.iterdir() if ".tmp-" in p.name]


def test_cli_check_an_unwritable_index_is_one_line(broken_copy: Path, capsys) -> None:
    folder = index_folder_in_root(open_speedplus(broken_copy), "train")
    shutil.rmtree(folder, ignore_errors=True)  # one a benchmark test left in the shared root
    folder.write_text("")  # a file where the folder goes
    assert main(["data", "check", str(broken_copy), "--write-index"]) == 2
    err = capsys.readouterr().err
    assert "train.mask-index" in err and len(err.strip().splitlines()) == 1
