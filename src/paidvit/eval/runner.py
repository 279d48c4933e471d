"""The evaluation runner: a model's predictions on SPEED+ domains, with a pluggable box source.

By default every image is cropped around its ground-truth box exactly as in validation
(:class:`paidvit.data.PoseDataset` in test mode, pad ``data.pad``) and predicted with
:func:`paidvit.train.validate.predict_split`. A :class:`BoxSource` replaces the
ground-truth box by any other (e.g. a detector-free localisation pass): the crop is then
``crop_from_box(box, data.pad)`` around the given box, resampled from the full image
with :func:`paidvit.inference.images.make_inputs` (the raw-image inference path), and
the predictions record the IoU of the given box with the label pose's keypoint box.

The label pose of every prediction is the label file's own ``q_vbs2tango_true`` and
``r_Vo2To_vbs_true``, so an evaluation and the score of its Kelvins submission see the
same numbers exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
import torch
from torch import Tensor
from tqdm.auto import tqdm

from ..config import Config
from ..constants import TANGO_KEYPOINTS_M
from ..data import PoseDataset, SampleRecord, SpeedPlusRoot, build_loader
from ..geometry import (
    box_from_points,
    box_iou,
    crop_from_box,
    encode_pose,
    project_points,
    rotmat_to_quat,
    speedplus_label_to_pose,
)
from ..models import PaidViT, backbone_mean_std
from .predictions import DomainPredictions, concat_predictions


class BoxSource(Protocol):
    """Where the crops come from when not from the ground truth.

    ``name`` is recorded in the metrics; ``boxes`` gives, for the records of one batch
    and their grey images ``(H, W)`` float32 in [0, 1], boxes ``(B, 4)`` =
    ``(x1, y1, x2, y2)`` in full-image pixels.
    """

    name: str

    def boxes(self, records: Sequence[SampleRecord], images: Sequence[np.ndarray]) -> Tensor: ...


@dataclass(frozen=True)
class EvalSettings:
    """How to run: device, batch size, data workers, progress bar."""

    device: torch.device
    batch_size: int
    num_workers: int = 0
    progress: bool = True


def eval_dataset(model: PaidViT, cfg: Config, records: list[SampleRecord], root: SpeedPlusRoot):
    """The test-mode :class:`PoseDataset` of ``records`` for ``model`` (no augmentation)."""
    mean, std = backbone_mean_std(cfg.model.backbone)
    return PoseDataset(
        records,
        root.camera,
        data_cfg=cfg.data,
        augment_cfg=cfg.augment,
        img_size=model.img_size,
        patch_size=model.patch_size,
        mean=mean,
        std=std,
        train=False,
        seed=cfg.train.seed,
        rotation_target=model.rotation_target,
        depth_ref_m=model.depth_ref_m,
    )


def with_label_poses(pred: DomainPredictions, records: Sequence[SampleRecord]) -> DomainPredictions:
    """``pred`` with ``q_gt``/``t_gt`` taken verbatim from the label file entries."""
    by_entry = {r.entry: r for r in records}
    rows = [by_entry[int(e)] for e in pred.entries]
    return replace(
        pred,
        q_gt=np.array([r.q_wxyz for r in rows], dtype=np.float64),
        t_gt=np.array([r.t_cam_obj_m for r in rows], dtype=np.float64),
    )


def predict_domain(
    model: PaidViT,
    cfg: Config,
    root: SpeedPlusRoot,
    domain: str,
    settings: EvalSettings,
    box_source: BoxSource | None = None,
) -> DomainPredictions:
    """Predictions for every image of ``domain`` (a canonical split name) of ``root``."""
    from ..train.validate import predict_split

    records = root.split(domain)
    if box_source is not None:
        return _predict_with_boxes(model, cfg, root, domain, records, settings, box_source)
    loader = build_loader(
        eval_dataset(model, cfg, records, root),
        batch_size=settings.batch_size,
        shuffle=False,
        num_workers=settings.num_workers,
        seed=cfg.train.seed,
    )
    batches = tqdm(loader, desc=domain, unit="batch", disable=not settings.progress)
    entries = [r.entry for r in records]
    pred = predict_split(model, batches, domain, entries, settings.device)
    if pred is None:
        raise ValueError(f"{domain}: no images")
    return with_label_poses(pred, records)


def keypoint_boxes(records: Sequence[SampleRecord], root: SpeedPlusRoot) -> Tensor:
    """Boxes ``(B, 4)`` around the 11 Tango keypoints and the body origin under the label poses."""
    q = torch.tensor([r.q_wxyz for r in records], dtype=torch.float64)
    t = torch.tensor([r.t_cam_obj_m for r in records], dtype=torch.float64)
    R, t = speedplus_label_to_pose(q, t)
    keypoints = torch.tensor(TANGO_KEYPOINTS_M, dtype=torch.float64)
    points = torch.cat((keypoints, torch.zeros(1, 3, dtype=torch.float64)))  # (12, 3)
    x_cam = points @ R.transpose(-1, -2) + t[:, None]  # (B, 12, 3)
    uv = project_points(x_cam, root.camera.K, root.camera.dist)  # (B, 12, 2)
    return box_from_points(uv, root.camera.image_size)


@torch.no_grad()
def _predict_boxes_batch(
    model: PaidViT,
    cfg: Config,
    root: SpeedPlusRoot,
    domain: str,
    records: Sequence[SampleRecord],
    box_source: BoxSource,
    device: torch.device,
) -> DomainPredictions:
    from ..inference.images import InputSpec, make_inputs, read_image

    grays = [read_image(r.image_path) for r in records]  # (H, W) float32 in [0, 1]
    boxes = box_source.boxes(records, grays).to(torch.float64)  # (B, 4)
    crop = crop_from_box(boxes, cfg.data.pad)  # (B, 3)
    spec = InputSpec.from_model_config(cfg.model)
    image = make_inputs(grays, crop, spec)  # (B, 3, S, S)
    out = model(image.to(device), with_mask=False, with_aux=False)
    B = len(records)
    K, dist = root.camera.K.expand(B, 3, 3), root.camera.dist.expand(B, 5)
    pose = out.pose.double().cpu()  # (B, 9)
    R, t = model.recover(pose, K, dist, crop)
    q_gt = torch.tensor([r.q_wxyz for r in records], dtype=torch.float64)
    t_gt = torch.tensor([r.t_cam_obj_m for r in records], dtype=torch.float64)
    R_gt, _ = speedplus_label_to_pose(q_gt, t_gt)
    U, r6d = encode_pose(R_gt, t_gt, K, dist, crop, model.depth_ref_m, model.rotation_target)
    return DomainPredictions(
        domain=domain,
        filenames=[r.filename for r in records],
        entries=np.array([r.entry for r in records], dtype=np.int64),
        q_pred=rotmat_to_quat(R).numpy(),
        t_pred=t.numpy(),
        q_gt=q_gt.numpy(),
        t_gt=t_gt.numpy(),
        residual=(pose - torch.cat((U, r6d), dim=-1)).numpy(),
        logvar=None if out.pose_logvar is None else out.pose_logvar.double().cpu().numpy(),
        box_iou=box_iou(boxes, keypoint_boxes(records, root)).numpy(),
    )


def _predict_with_boxes(
    model: PaidViT,
    cfg: Config,
    root: SpeedPlusRoot,
    domain: str,
    records: list[SampleRecord],
    settings: EvalSettings,
    box_source: BoxSource,
) -> DomainPredictions:
    was_training = model.training
    model.eval()
    starts = range(0, len(records), settings.batch_size)
    parts = []
    try:
        for start in tqdm(
            starts,
            desc=f"{domain} ({box_source.name})",
            unit="batch",
            disable=not settings.progress,
        ):
            chunk = records[start : start + settings.batch_size]
            parts.append(
                _predict_boxes_batch(model, cfg, root, domain, chunk, box_source, settings.device)
            )
    finally:
        model.train(was_training)
    return concat_predictions(parts)
