"""The trainer's data: checked records, the training loader and the validation loaders.

Rank 0 checks the dataset (:func:`paidvit.data.prepare_records`) and hands the records,
or the one-line error, to every rank, so that all ranks fail together on a broken
dataset. With ``data.skip_bad`` the entries left out of every split are listed in one
file of the run folder (:func:`paidvit.data.write_skipped`). A config that trains the
mask head (``loss.mask > 0``) refuses a training split without masks
(:func:`require_masks`). Validation covers
``data.val_split`` and every ``eval.domains`` split present in the root (lightbox and
sunlamp when they are there).

Masks come from each split's mask index (``data.mask_index``; rank 0 builds it when
missing or stale, :func:`paidvit.data.mask_index.ensure_mask_index`), FPM partners from
the training split's thumbnail index (``data.thumb_index``, likewise,
:func:`paidvit.data.thumb_index.ensure_thumb_index`); only the training
set of a stage with a mask head builds mask targets. ``data.augment_device`` decides
where the training views are augmented (:func:`augment_on_device`).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..config import Config
from ..data import (
    PoseBatch,
    PoseDataset,
    PoseLoader,
    SampleRecord,
    SpeedPlusRoot,
    build_loader,
    check_dataset,
    open_speedplus,
    prepare_records,
    write_skipped,
)
from ..data.decoding import REGION_DECODING
from ..data.gpu_augment import DeviceAugment
from ..data.mask_index import MaskIndex, ensure_mask_index
from ..data.speedplus import canonical_split
from ..data.thumb_index import ThumbIndex, ensure_thumb_index
from ..errors import UserError
from ..models import backbone_mean_std
from .distributed import DistEnv, broadcast_object

logger = logging.getLogger(__name__)


@dataclass
class ValSplit:
    """A validation split: its test-mode loader (this rank's shard) and entry numbers.

    ``entries[i]`` is the label-file entry of dataset index ``i``.
    """

    domain: str
    loader: PoseLoader
    entries: np.ndarray


@dataclass
class TrainData:
    """The training loader, its length in batches per epoch, the validation splits, and
    what augments a training batch on the device (None: the workers did)."""

    train: PoseLoader
    steps_per_epoch: int
    val: list[ValSplit]
    device_augment: DeviceAugment | None = None

    def to_device(self, batch: PoseBatch, device: torch.device) -> PoseBatch:
        """A training batch on ``device``, its photometric augmentation applied."""
        batch = batch.to(device, non_blocking=True)
        return batch if self.device_augment is None else self.device_augment(batch)

    def train_batches(self, epoch: int, start_batch: int = 0) -> Iterator[PoseBatch]:
        """The batches of ``epoch`` from batch ``start_batch`` on (exactly those of a full epoch).

        The first ``start_batch`` batches are skipped without being loaded
        (:meth:`PoseLoader.set_epoch`): a resumed run starts at once with what an
        uninterrupted run sees next.
        """
        self.train.set_epoch(epoch, start_batch)
        return iter(self.train)


def batches_per_epoch(num_samples: int, world_size: int, batch_size: int) -> int:
    """Full per-rank batches of one epoch (shards of ``num_samples // world_size``, the last
    partial batch dropped)."""
    return (num_samples // world_size) // batch_size


def validation_splits(cfg: Config, root: SpeedPlusRoot) -> list[str]:
    """``data.val_split`` first, then each ``eval.domains`` split whose label file exists."""
    available = set(root.available_splits())
    val = canonical_split(cfg.data.val_split)
    if val not in available:
        raise UserError(f"{root.label_file(val)}: validation labels not found (data.val_split)")
    extra = [canonical_split(d) for d in cfg.eval.domains]
    return [val, *dict.fromkeys(d for d in extra if d in available and d != val)]


def require_masks(cfg: Config, root: SpeedPlusRoot, split: str, records: list[SampleRecord]):
    """Refuse to train the mask head on a split without masks; warn on a partial set.

    With masks for only some images, L_mask learns from those (it is a mean over the
    images that have one) and the other crops are taken around the projected keypoints;
    the count is logged. Raises :class:`UserError` (one line) when no image has a mask.
    """
    if cfg.loss.mask <= 0:
        return
    folder = root.label_file(split).parent / "masks"
    with_mask = sum(r.mask_path is not None for r in records)
    if with_mask == 0:
        raise UserError(
            f"{folder}: no masks for the {len(records)} images of {split}, but loss.mask = "
            f"{cfg.loss.mask:g} trains the mask head on them; SPEED+ ships no masks (make them "
            "as <image stem>.png in that folder: docs/conventions.md §3), or train without "
            "the mask term: --set loss.mask=0"
        )
    if with_mask < len(records):
        logger.warning(
            "%s: masks for %d of %d images (%.1f %%, %s): L_mask learns from those only; the "
            "crops of the others are taken around the projected keypoints",
            split, with_mask, len(records), 100 * with_mask / len(records), folder,
        )  # fmt: skip


def _write_skipped(root: SpeedPlusRoot, kept: dict[str, list[SampleRecord]], run_dir: Path) -> None:
    """List every split's skipped entries in one file of ``run_dir`` (when any were skipped)."""
    read = {split: root.read_split(split) for split in kept}
    if all(len(kept[s]) == len(recs) + len(bad) for s, (recs, bad) in read.items()):
        return
    path = write_skipped(check_dataset(root, list(kept), decode=True), run_dir)
    logger.warning("skipped dataset entries are listed in %s", path)


def augment_on_device(mode: str, device: torch.device) -> bool:
    """``data.augment_device`` → whether training views are augmented on ``device``.

    ``cpu``: in the workers. ``auto``: on the device when it is a GPU, else in the
    workers. ``cuda``: on the training device whatever it is (on a CPU-only machine the
    batched torch path then runs on the CPU, in the training process; a warning says so).
    """
    if mode == "cpu" or (mode == "auto" and device.type != "cuda"):
        return False
    if device.type != "cuda":
        logger.warning("data.augment_device=cuda but training runs on %s: the batched "
                       "augmentation runs there, in the training process", device)  # fmt: skip
    return True


def _mask_indexes(
    cfg: Config, root: SpeedPlusRoot, records: dict[str, list[SampleRecord]]
) -> dict[str, str | None]:
    """Split → folder of an up-to-date mask index (None: decode the PNGs), on rank 0."""
    if not cfg.data.mask_index or cfg.data.cache is not None:
        return dict.fromkeys(records)
    workers = max(1, cfg.data.num_workers)
    indexes = {s: ensure_mask_index(root, s, recs, workers) for s, recs in records.items()}
    return {s: None if index is None else str(index.folder) for s, index in indexes.items()}


def _thumb_index(cfg: Config, root: SpeedPlusRoot, split: str, records: list[SampleRecord]):
    """Folder of an up-to-date thumbnail index of the training split, on rank 0 (None: the
    FPM partners are decoded, or come from elsewhere: a crop cache, ``fpm.extra_dir``)."""
    fpm = cfg.augment.fpm
    fires = cfg.augment.enabled and fpm.p > 0 and fpm.lambda_max > 0 and not fpm.extra_dir
    if not (cfg.data.thumb_index and fires) or cfg.data.cache is not None:
        return None
    index = ensure_thumb_index(root, split, records, max(1, cfg.data.num_workers))
    return None if index is None else str(index.folder)


def _checked_records(
    cfg: Config, env: DistEnv, run_dir: Path, skip_bad: bool
) -> tuple[SpeedPlusRoot, dict[str, list[SampleRecord]], dict[str, str | None], str | None]:
    """Records of the training and validation splits, checked on rank 0, on every rank,
    with the folders of their mask indexes and of the training split's thumbnail index."""
    result: tuple[str, object] = ("ok", None)
    if env.is_main:
        try:
            root = open_speedplus(cfg.data.root)
            splits = [canonical_split(cfg.data.train_split), *validation_splits(cfg, root)]
            records = {s: prepare_records(root, s, skip_bad=skip_bad) for s in splits}
            require_masks(cfg, root, splits[0], records[splits[0]])
            _write_skipped(root, records, run_dir)
            thumbs = _thumb_index(cfg, root, splits[0], records[splits[0]])
            result = ("ok", (records, _mask_indexes(cfg, root, records), thumbs))
        except UserError as exc:
            result = ("error", str(exc))
    status, payload = broadcast_object(env, result)
    if status == "error":
        raise UserError(payload)
    records, indexes, thumbs = payload  # type: ignore[misc]
    return open_speedplus(cfg.data.root), records, indexes, thumbs


def _dataset(
    cfg: Config,
    root: SpeedPlusRoot,
    records: list[SampleRecord],
    patch_size: int,
    index: str | None,
    train: bool,
    on_device: bool = False,
    thumbs: str | None = None,
) -> PoseDataset:
    mean, std = backbone_mean_std(cfg.model.backbone)
    return PoseDataset(
        records, root.camera, data_cfg=cfg.data, augment_cfg=cfg.augment,
        img_size=cfg.model.backbone.img_size, patch_size=patch_size, mean=mean, std=std,
        train=train, seed=cfg.train.seed, rotation_target=cfg.model.rotation_target,
        depth_ref_m=cfg.model.depth_ref_m, mask_index=None if index is None else MaskIndex(index),
        thumb_index=None if thumbs is None else ThumbIndex(thumbs),
        mask_targets=train and cfg.loss.mask > 0, rotated_mask=False,
        augment_on_device=on_device,
    )  # fmt: skip


def build_train_data(
    cfg: Config, env: DistEnv, run_dir: Path, patch_size: int, skip_bad: bool
) -> TrainData:
    """Check the dataset and build the loaders of this rank.

    Raises :class:`UserError` (one line, on every rank) for a missing or broken dataset
    unless ``skip_bad``, and when the training split has less than one global batch.
    """
    root, records, indexes, thumbs = _checked_records(cfg, env, run_dir, skip_bad)
    train_split = canonical_split(cfg.data.train_split)
    tc, workers = cfg.train, cfg.data.num_workers
    on_device = augment_on_device(cfg.data.augment_device, env.device)
    train_set = _dataset(cfg, root, records.pop(train_split), patch_size, indexes[train_split],
                         train=True, on_device=on_device, thumbs=thumbs)  # fmt: skip
    steps = batches_per_epoch(len(train_set), env.world_size, tc.batch_size)
    if steps == 0:
        raise UserError(
            f"{root.label_file(train_split)}: {len(train_set)} training samples, fewer than one "
            f"global batch ({env.world_size} × train.batch_size={tc.batch_size})"
        )
    train = build_loader(
        train_set, batch_size=tc.batch_size, shuffle=True, num_workers=workers, seed=tc.seed,
        world_size=env.world_size, rank=env.rank, drop_last=True,
    )  # fmt: skip
    val = []
    for domain, recs in records.items():
        dataset = _dataset(cfg, root, recs, patch_size, indexes[domain], train=False)
        loader = build_loader(
            dataset, batch_size=cfg.eval.batch_size, shuffle=False, num_workers=workers,
            seed=tc.seed, world_size=env.world_size, rank=env.rank, drop_last=False,
        )  # fmt: skip
        val.append(ValSplit(domain, loader, np.asarray([r.entry for r in recs], dtype=np.int64)))
    logger.info(
        "data: %d training samples (%d batches/epoch/rank), validation %s",
        len(train_set), steps, {v.domain: len(v.entries) for v in val},
    )  # fmt: skip
    if cfg.data.region_decode and not REGION_DECODING and cfg.data.cache is None:
        logger.warning("data.region_decode: the C extension paidvit.data._jpeg_region is not "
                       "built (no C compiler or libjpeg-dev when paidvit was installed), so "
                       "whole JPEGs are decoded; reinstall with them for ~1.4x the samples per "
                       "worker (README, Installation)")  # fmt: skip
    return TrainData(train, steps, val, train_set.device_augment())
