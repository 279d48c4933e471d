"""Batched loading: sampler, worker seeding, collation into :class:`PoseBatch`.

The sampler runs in the main process and hands the workers ``(epoch, index)`` pairs, so
the epoch reaches the (possibly persistent) workers without any shared state and every
sample depends only on ``(seed, epoch, index)``: for a given seed and world size the
batches are the same whatever ``num_workers`` is, and a resumed run reproduces them.
"""

from __future__ import annotations

from torch.utils.data import DataLoader

from .batch import PoseBatch
from .dataset import PoseDataset, Sample


def collate_pose_batch(samples: list[Sample]) -> PoseBatch:
    """Stack samples of :class:`PoseDataset` into a :class:`PoseBatch`."""
    raise NotImplementedError


class PoseLoader(DataLoader):
    """A DataLoader yielding :class:`PoseBatch`; call :meth:`set_epoch` before each epoch."""

    def set_epoch(self, epoch: int) -> None:
        raise NotImplementedError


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
    each worker seeds torch, numpy and OpenCV from ``(seed, rank, worker id)`` and uses
    one OpenCV and torch thread.
    """
    raise NotImplementedError
