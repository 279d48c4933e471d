"""Process-group set-up for torchrun DDP (NCCL on GPU, gloo on CPU) and small collectives.

``torchrun`` sets ``RANK``, ``LOCAL_RANK``, ``WORLD_SIZE``, ``MASTER_ADDR`` and
``MASTER_PORT``; without them the process is a world of one and no group is created.
Every collective below is a no-op in a world of one, so the training loop reads the
same on one process and on many.
"""

from __future__ import annotations

import datetime
import hashlib
import logging
import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist
from torch import nn

from ..errors import UserError
from .runtime import resolve_device

logger = logging.getLogger(__name__)

COLLECTIVE_TIMEOUT = datetime.timedelta(minutes=30)
"""How long a rank waits in a collective: covers rank 0 checking a large dataset on a slow
filesystem or writing a checkpoint while the others wait (NCCL's default is 10 min)."""


@dataclass(frozen=True)
class DistEnv:
    """Where this process sits in the job.

    Attributes:
        rank: global rank; local_rank: rank on this node (selects the GPU);
        world_size: number of processes; device: this process's device;
        backend: ``nccl``, ``gloo`` or None (world of one, no process group).
    """

    rank: int = 0
    local_rank: int = 0
    world_size: int = 1
    device: torch.device = torch.device("cpu")
    backend: str | None = None

    @property
    def is_main(self) -> bool:
        """Rank 0: the process that writes logs, metrics and checkpoints."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.backend is not None


def _env_int(name: str, default: int) -> int:
    value = os.environ.get(name)
    if value is None:
        return default
    try:
        return int(value)
    except ValueError:
        raise UserError(f"environment variable {name}={value!r} is not an integer") from None


def init_distributed(device_name: str) -> DistEnv:
    """Join the torchrun job described by the environment, or make a world of one.

    The backend is NCCL when this process runs on a GPU, gloo otherwise. Call
    :func:`teardown` at the end (also after an error).
    """
    world_size = _env_int("WORLD_SIZE", 1)
    rank, local_rank = _env_int("RANK", 0), _env_int("LOCAL_RANK", 0)
    device = resolve_device(device_name, local_rank)
    if world_size == 1:
        return DistEnv(device=device)
    backend = "nccl" if device.type == "cuda" else "gloo"
    if device.type == "cuda":
        torch.cuda.set_device(device)
    dist.init_process_group(
        backend=backend,
        device_id=device if backend == "nccl" else None,
        timeout=COLLECTIVE_TIMEOUT,
    )
    logger.debug("rank %d/%d joined the %s group on %s", rank, world_size, backend, device)
    return DistEnv(rank, local_rank, world_size, device, backend)


def teardown(env: DistEnv, synchronise: bool = True) -> None:
    """Barrier, then ``destroy_process_group`` (without the barrier gloo may abort a rank).

    ``synchronise=False`` skips the barrier: after an error on this rank alone the others
    may never reach it (torchrun then stops them).
    """
    if env.distributed and dist.is_initialized():
        if synchronise:
            dist.barrier()
        dist.destroy_process_group()


def barrier(env: DistEnv) -> None:
    if env.distributed:
        dist.barrier()


def all_reduce_sum(env: DistEnv, values: torch.Tensor) -> torch.Tensor:
    """Element-wise sum over ranks (a copy; the input is left unchanged)."""
    out = values.detach().clone()
    if env.distributed:
        dist.all_reduce(out, op=dist.ReduceOp.SUM)
    return out


def broadcast_object(env: DistEnv, obj: Any) -> Any:
    """Rank 0's ``obj`` on every rank (picklable objects)."""
    if not env.distributed:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def all_gather_objects(env: DistEnv, obj: Any) -> list[Any]:
    """Every rank's ``obj``, in rank order, on every rank."""
    if not env.distributed:
        return [obj]
    out: list[Any] = [None] * env.world_size
    dist.all_gather_object(out, obj)
    return out


def state_digest(module: nn.Module) -> str:
    """SHA-256 of the bytes of every parameter and buffer (equal digests: equal weights)."""
    h = hashlib.sha256()
    for name, tensor in module.state_dict().items():
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def weights_in_sync(env: DistEnv, module: nn.Module) -> list[str]:
    """The per-rank :func:`state_digest` of ``module``; logs an error when ranks differ."""
    digests = all_gather_objects(env, state_digest(module))
    if len(set(digests)) > 1 and env.is_main:
        logger.error("the ranks' weights differ (DDP out of sync): %s", digests)
    return digests
