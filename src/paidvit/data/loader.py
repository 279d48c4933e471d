"""Batched loading: sampler, worker seeding, collation into :class:`PoseBatch`.

The sampler runs in the main process and hands the workers ``(epoch, index)`` pairs, so
the epoch reaches the (possibly persistent) workers without any shared state and every
sample depends only on ``(seed, epoch, index)``: for a given seed and world size the
batches are the same whatever ``num_workers`` is, and a resumed run reproduces them.
Sharding and shuffling are :class:`~torch.utils.data.DistributedSampler`'s (for
``world_size == 1`` too); like it, without ``drop_last`` a shard is padded with repeated
samples to an equal length when the dataset does not divide by the world size.
"""

from __future__ import annotations

import itertools
import random
from collections.abc import Iterator

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader, DistributedSampler, Sampler, get_worker_info

from .batch import PendingAugment, PoseBatch, PoseView
from .dataset import PoseDataset, Sample, View

_PENDING = ("params", "noise_seeds", "motion_kernel", "partner", "pose")
"""View keys of an augmentation drawn in the worker, applied on the device."""


def _stack_views(views: list[View]) -> PoseView:
    stacked = {name: torch.stack([v[name] for v in views]) for name in views[0]}
    pending = {k: stacked.pop(k) for k in _PENDING if k in stacked}
    return PoseView(**stacked, pending=PendingAugment(**pending) if pending else None)


def collate_pose_batch(samples: list[Sample]) -> PoseBatch:
    """Stack samples of :class:`PoseDataset` into a :class:`PoseBatch`."""
    first = samples[0]

    def views(kind: str) -> PoseView | None:
        return None if first[kind] is None else _stack_views([s[kind] for s in samples])

    theta = None
    if first["theta_rad"] is not None:
        theta = torch.tensor([s["theta_rad"] for s in samples], dtype=torch.float32)
    return PoseBatch(
        plain=views("plain"), weak=views("weak"), rotated=views("rotated"),
        theta_rad=theta, index=torch.tensor([s["index"] for s in samples], dtype=torch.int64),
        filenames=[s["filename"] for s in samples],
    )  # fmt: skip


class EpochSampler(Sampler[tuple[int, int]]):
    """Yields ``(epoch, index)`` for this rank's shard of an epoch, from position ``start``."""

    def __init__(self, inner: DistributedSampler) -> None:
        self.inner = inner
        self.epoch = 0
        self.start = 0

    def set_epoch(self, epoch: int, start: int = 0) -> None:
        self.epoch, self.start = epoch, start
        self.inner.set_epoch(epoch)

    def __iter__(self) -> Iterator[tuple[int, int]]:
        return ((self.epoch, i) for i in itertools.islice(self.inner, self.start, None))

    def __len__(self) -> int:
        return max(len(self.inner) - self.start, 0)


class PoseLoader(DataLoader):
    """A DataLoader yielding :class:`PoseBatch`; call :meth:`set_epoch` before each epoch."""

    def set_epoch(self, epoch: int, start_batch: int = 0) -> None:
        """Iterate ``epoch``'s batches from batch ``start_batch`` on (resuming mid-epoch).

        The skipped batches are not loaded: the shard's order is the sampler's and every
        sample depends only on ``(seed, epoch, index)``, so the batches from
        ``start_batch`` on are exactly those of a full pass.
        """
        self.sampler.set_epoch(epoch, start_batch * (self.batch_size or 1))


def _init_worker(worker_id: int) -> None:
    """Seed every library a worker might use from its torch seed (torch itself already
    runs one thread per worker). OpenCV's thread count is set before the fork, in
    :func:`build_loader`: reconfiguring its pool in a forked child can deadlock."""
    seed = get_worker_info().seed % 2**32
    random.seed(seed)
    np.random.seed(seed)  # noqa: NPY002  the global RNG, for libraries that use it
    cv2.setRNGSeed(seed % 2**31)


def build_loader(
    dataset: PoseDataset,
    *,
    batch_size: int,
    shuffle: bool,
    num_workers: int,
    seed: int,
    world_size: int = 1,
    rank: int = 0,
    drop_last: bool = False,
) -> PoseLoader:
    """A loader over this process's shard (``DistributedSampler`` semantics for any world size).

    Pinned memory when CUDA is available, persistent workers when ``num_workers > 0``;
    each worker seeds torch, numpy and OpenCV from ``(seed, rank, worker id)`` and runs
    one torch and one OpenCV thread. With workers, OpenCV is set to one thread in this
    process too (the workers inherit it; a forked worker cannot safely change it).
    The dataset's own randomness comes from ``(dataset.seed, epoch, index)`` only.
    """
    if num_workers > 0:
        cv2.setNumThreads(1)
    inner = DistributedSampler(
        dataset, num_replicas=world_size, rank=rank, shuffle=shuffle, seed=seed,
        drop_last=drop_last,
    )  # fmt: skip
    generator = torch.Generator().manual_seed(seed * 1000 + rank)
    return PoseLoader(
        dataset,
        batch_size=batch_size,
        sampler=EpochSampler(inner),
        num_workers=num_workers,
        collate_fn=collate_pose_batch,
        pin_memory=torch.cuda.is_available(),
        drop_last=drop_last,
        persistent_workers=num_workers > 0,
        worker_init_fn=_init_worker if num_workers > 0 else None,
        generator=generator,
    )
