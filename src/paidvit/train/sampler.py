"""A resumable distributed sampler: the epoch's order is a pure function of (seed, epoch).

Each rank takes every ``world_size``-th index of one permutation (torch's
:class:`~torch.utils.data.DistributedSampler`), and :meth:`ResumableSampler.skip` drops
the batches already consumed, so a resumed run sees exactly the batches it would have
seen without the interruption. Validation uses :func:`shard_indices` (no padding, no
shuffling: every image once over the ranks).
"""

from __future__ import annotations

from collections.abc import Iterator, Sized

from torch.utils.data import DistributedSampler


class ResumableSampler(DistributedSampler):
    """:class:`DistributedSampler` (shuffled, ``drop_last``) that can start mid-epoch.

    Args:
        dataset: anything with ``len``.
        world_size, rank: this process's shard.
        seed: the permutation of epoch ``e`` is drawn from ``seed + e``.
        batch_size: per-rank batch size (for :meth:`skip`).
    """

    def __init__(self, dataset: Sized, world_size: int, rank: int, seed: int, batch_size: int):
        super().__init__(
            dataset, num_replicas=world_size, rank=rank, shuffle=True, seed=seed, drop_last=True
        )
        self.batch_size = batch_size
        self._skip_samples = 0

    def skip(self, batches: int) -> None:
        """Leave out the first ``batches`` batches of the next iteration only."""
        self._skip_samples = batches * self.batch_size

    def __iter__(self) -> Iterator[int]:
        indices = list(super().__iter__())
        start, self._skip_samples = self._skip_samples, 0
        return iter(indices[start:])

    def __len__(self) -> int:
        return self.num_samples - self._skip_samples


def batches_per_epoch(num_samples: int, world_size: int, batch_size: int) -> int:
    """Full per-rank batches of one epoch (the last partial batch is dropped)."""
    return (num_samples // world_size) // batch_size


def shard_indices(num_samples: int, world_size: int, rank: int) -> list[int]:
    """Indices ``rank, rank + W, ...``: a disjoint cover of ``range(num_samples)`` over ranks."""
    return list(range(rank, num_samples, world_size))
