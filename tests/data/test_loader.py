"""Loading: PoseBatch collation, determinism across workers and epochs, sharding."""

from __future__ import annotations

import torch

from paidvit.data import ILLUM_TARGET_NAMES, PoseBatch, build_loader

from .conftest import make_dataset

G3 = {"paired_views": True, "se2_view": True}


def _batches(loader, epoch: int, n: int = 2) -> list[PoseBatch]:
    loader.set_epoch(epoch)
    return [b for _, b in zip(range(n), loader, strict=False)]


def _assert_same(a: PoseBatch, b: PoseBatch) -> None:
    assert a.filenames == b.filenames
    torch.testing.assert_close(a.index, b.index)
    for kind in ("plain", "weak", "rotated"):
        va, vb = getattr(a, kind), getattr(b, kind)
        for name in ("image", "crop", "U", "r6d", "mask", "illum"):
            torch.testing.assert_close(getattr(va, name), getattr(vb, name), rtol=0, atol=0)


def test_collated_batch_shapes(mini) -> None:
    ds = make_dataset(mini, data=G3, img_size=64)
    batch = next(iter(build_loader(ds, batch_size=4, shuffle=True, num_workers=0, seed=0)))
    assert isinstance(batch, PoseBatch) and len(batch.filenames) == 4
    for view in (batch.plain, batch.weak, batch.rotated):
        assert view.image.shape == (4, 3, 64, 64) and view.image.dtype == torch.float32
        assert view.mask.shape == (4, 1, 16, 16) and view.has_mask.dtype == torch.bool
        assert view.K.shape == (4, 3, 3) and view.dist.shape == (4, 5)
        assert view.U.shape == (4, 3) and view.r6d.shape == (4, 6)
        assert view.illum.shape == (4, len(ILLUM_TARGET_NAMES))
        assert view.keypoints.shape == (4, 11, 2)
    assert batch.theta_rad.shape == (4,) and batch.index.dtype == torch.int64
    moved = batch.to("cpu")
    assert moved.rotated is not None and moved.plain.keypoints is not None
    test = make_dataset(mini, "validation", train=False, img_size=64)
    plain_only = next(iter(build_loader(test, batch_size=3, shuffle=False, num_workers=0, seed=0)))
    assert plain_only.weak is None and plain_only.rotated is None and plain_only.theta_rad is None
    assert plain_only.index.tolist() == [0, 1, 2]


def test_same_batches_whatever_the_number_of_workers(mini) -> None:
    ds = make_dataset(mini, data=G3, img_size=64, seed=3)
    serial = build_loader(ds, batch_size=3, shuffle=True, num_workers=0, seed=5)
    parallel = build_loader(ds, batch_size=3, shuffle=True, num_workers=2, seed=5)
    for epoch in (0, 1):
        for a, b in zip(_batches(serial, epoch), _batches(parallel, epoch), strict=True):
            _assert_same(a, b)


def test_epochs_differ_and_a_resumed_epoch_repeats(mini) -> None:
    ds = make_dataset(mini, data=G3, img_size=64, seed=3)
    loader = build_loader(ds, batch_size=4, shuffle=True, num_workers=0, seed=5)
    first, second = _batches(loader, 0), _batches(loader, 1)
    assert first[0].filenames != second[0].filenames
    resumed = build_loader(make_dataset(mini, data=G3, img_size=64, seed=3), batch_size=4,
                           shuffle=True, num_workers=0, seed=5)  # fmt: skip
    for a, b in zip(second, _batches(resumed, 1), strict=True):
        _assert_same(a, b)


def test_starting_mid_epoch_gives_the_remaining_batches_without_loading_the_skipped(
    mini, monkeypatch
) -> None:
    ds = make_dataset(mini, data=G3, img_size=32, seed=3)
    loader = build_loader(ds, batch_size=2, shuffle=True, num_workers=0, seed=5)
    loader.set_epoch(1)
    full = list(loader)
    loaded = []
    original = type(ds).__getitem__
    monkeypatch.setattr(type(ds), "__getitem__", lambda self, key: loaded.append(key[1])
                        or original(self, key))  # fmt: skip
    loader.set_epoch(1, start_batch=2)
    rest = list(loader)
    assert len(rest) == len(full) - 2 >= 1
    for a, b in zip(full[2:], rest, strict=True):
        _assert_same(a, b)
    assert sorted(loaded) == sorted(i for b in full[2:] for i in b.index.tolist())
    loader.set_epoch(2)  # the next epoch starts at its beginning again
    assert len(list(loader)) == len(full)


def test_distributed_shards_are_disjoint_and_cover_the_split(mini) -> None:
    ds = make_dataset(mini, img_size=32, data={"paired_views": False, "se2_view": False})
    seen = []
    for rank in (0, 1):
        loader = build_loader(ds, batch_size=2, shuffle=True, num_workers=0, seed=1,
                              world_size=2, rank=rank)  # fmt: skip
        seen.append([i for b in _batches(loader, 0, 99) for i in b.index.tolist()])
    assert len(seen[0]) == len(seen[1]) == 6
    assert sorted(seen[0] + seen[1]) == list(range(12))
