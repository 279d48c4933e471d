"""Measure the wall time of one training step of a config on this machine, as it is now.

The lab turns a wall-clock budget into a step count with it
(:func:`paidvit.demo.budget.steps_for_budget`). The timed step is the real one: the
config's model, the full objective (every view the config asks for), AdamW, and batches
from the config's training data pipeline (:class:`paidvit.data.PoseDataset` with
augmentation, loaded with ``data.num_workers`` workers).
"""

from __future__ import annotations

import logging
import time

import torch

from ..config import Config
from ..data import ILLUM_TARGET_NAMES, PoseDataset, SpeedPlusRoot, build_loader
from ..data.speedplus import canonical_split
from ..errors import UserError
from ..losses import PaidVitObjective
from ..models import backbone_mean_std, build_model
from ..train.runtime import autocast, resolve_device, resolve_precision

logger = logging.getLogger(__name__)


def _train_dataset(cfg: Config, root: SpeedPlusRoot, n: int, patch_size: int) -> PoseDataset:
    mean, std = backbone_mean_std(cfg.model.backbone)
    records = root.split(canonical_split(cfg.data.train_split))[:n]
    return PoseDataset(
        records,
        root.camera,
        data_cfg=cfg.data,
        augment_cfg=cfg.augment,
        img_size=cfg.model.backbone.img_size,
        patch_size=patch_size,
        mean=mean,
        std=std,
        train=True,
        seed=cfg.train.seed,
        rotation_target=cfg.model.rotation_target,
        depth_ref_m=cfg.model.depth_ref_m,
    )


def seconds_per_step(cfg: Config, root: SpeedPlusRoot, *, steps: int = 4, warmup: int = 2) -> float:
    """The median wall time (s) of up to ``steps`` training steps after ``warmup`` untimed ones.

    Data loading is inside the timed interval, as in training, and so is the config's
    autocast precision; validation and checkpoints are not. Fewer steps are timed when
    the training split is short (at least one).
    """
    device = resolve_device(cfg.train.device)
    torch.manual_seed(cfg.train.seed)
    model = build_model(cfg.model, len(ILLUM_TARGET_NAMES)).to(device).train()
    objective = PaidVitObjective(cfg.loss, cfg.model)
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.train.base_lr)
    amp_dtype = resolve_precision(cfg.train.precision, device)
    batch_size = cfg.train.batch_size
    dataset = _train_dataset(cfg, root, (steps + warmup) * batch_size, model.patch_size)
    warmup = min(warmup, len(dataset) // batch_size - 1)
    loader = build_loader(
        dataset,
        batch_size=batch_size,
        shuffle=True,
        num_workers=cfg.data.num_workers,
        seed=cfg.train.seed,
        drop_last=True,
    )
    loader.set_epoch(0)
    times: list[float] = []
    start = time.perf_counter()
    for i, batch in enumerate(loader):
        with autocast(device, amp_dtype):
            loss = objective(model, batch.to(device)).total
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        now = time.perf_counter()
        if i >= warmup:
            times.append(now - start)
        start = now
    if not times:
        raise UserError(f"the training split has fewer than train.batch_size={batch_size} images")
    times.sort()
    median = times[len(times) // 2]
    logger.info(
        "calibration: %.3f s per step of %d images (median of %d)", median, batch_size, len(times)
    )
    return median


def thread_candidates(cfg: Config) -> list[int]:
    """The torch thread counts the lab times on a CPU: the cores the loader workers leave
    and all cores (one count where they agree or ``train.cpu_threads`` is set)."""
    from ..train.runtime import available_cores, cpu_threads

    if cfg.train.cpu_threads is not None:
        return [cfg.train.cpu_threads]
    return sorted({cpu_threads(None, cfg.data.num_workers), available_cores()})


def fastest_threads(cfg: Config, root: SpeedPlusRoot) -> tuple[int, float]:
    """``(threads, seconds per step)`` of the fastest of :func:`thread_candidates` on a CPU.

    On 2 cores with one loader worker, 2 threads were 6–12 % faster than 1 on the idle
    machine (docs/demo.md); 1 was faster under load, hence timing both. torch is left at
    the chosen count.
    """
    timed: dict[int, float] = {}
    for threads in thread_candidates(cfg):
        torch.set_num_threads(threads)
        timed[threads] = seconds_per_step(cfg, root)
    best = min(timed, key=timed.__getitem__)
    if len(timed) > 1:
        rates = ", ".join(f"{n} threads {s:.3f} s" for n, s in timed.items())
        logger.info("calibration: %s; %d torch threads", rates, best)
    torch.set_num_threads(best)
    return best, timed[best]
