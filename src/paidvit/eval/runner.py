"""The evaluation runner: a model's predictions on labelled SPEED+ domains, per box source.

Two ways to get a test crop's box (:mod:`paidvit.eval.boxes`):

* ``truth`` (no ``box_source``): the oracle crop around the ground-truth box, exactly as
  in validation (:class:`paidvit.data.PoseDataset` in test mode, pad ``data.pad``),
  predicted with :func:`paidvit.train.validate.predict_split`;
* a label-free :class:`~paidvit.eval.boxes.BoxSource` (``mask``, ``file``): the crop is
  ``crop_from_box(box, data.pad)`` around the source's box, resampled from the full image
  (:func:`paidvit.eval.unlabelled.predict_poses`, the raw-image inference path); the
  labels are attached afterwards (:func:`with_labels`), with the IoU of the given box
  with the label pose's keypoint box.

The label pose of every prediction is the label file's own ``q_vbs2tango_true`` and
``r_Vo2To_vbs_true``, so an evaluation and the score of its Kelvins submission see the
same numbers exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import torch
from torch import Tensor
from tqdm.auto import tqdm

from ..config import Config
from ..data import PoseDataset, SampleRecord, SpeedPlusRoot, build_loader
from ..geometry import (
    box_iou,
    encode_pose,
    speedplus_label_to_pose,
)
from ..inference.localization import keypoint_box
from ..inference.tta import RotationEnsemble
from ..models import PaidViT, backbone_mean_std
from .boxes import TRUTH, BoxSource
from .predictions import DomainPredictions
from .unlabelled import EvalSettings, PosePredictions, predict_poses

__all__ = ["BoxSource", "EvalSettings", "eval_dataset", "predict_domain", "with_labels"]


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


def rotation_ensemble(cfg: Config, k: int) -> RotationEnsemble | None:
    """The K-member test-time rotation ensemble for ``cfg``'s normalisation (None for K = 1)."""
    if k == 1:
        return None
    mean, std = backbone_mean_std(cfg.model.backbone)
    return RotationEnsemble.for_normalisation(k, mean, std)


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
    """Predictions for every image of ``domain`` (a canonical split name) of ``root``:
    around the ground-truth boxes (``box_source`` None, recorded as ``truth``) or the
    source's boxes."""
    from ..train.validate import predict_split

    records = root.split(domain)
    if box_source is not None:
        poses = predict_poses(model, cfg, root.camera, domain, records, box_source, settings)
        return with_labels(poses, records, root, model)
    loader = build_loader(
        eval_dataset(model, cfg, records, root),
        batch_size=settings.batch_size,
        shuffle=False,
        num_workers=settings.num_workers,
        seed=cfg.train.seed,
    )
    batches = tqdm(loader, desc=f"{domain} ({TRUTH} boxes)", unit="batch",
                   disable=not settings.progress)  # fmt: skip
    entries = [r.entry for r in records]
    pred = predict_split(model, batches, domain, entries, settings.device,
                         ensemble=rotation_ensemble(cfg, settings.tta))  # fmt: skip
    if pred is None:
        raise ValueError(f"{domain}: no images")
    return replace(with_label_poses(pred, records), box_source=TRUTH)


def keypoint_boxes(records: Sequence[SampleRecord], root: SpeedPlusRoot) -> Tensor:
    """Boxes ``(B, 4)`` around the 11 Tango keypoints and the body origin under the label poses."""
    q = torch.tensor([r.q_wxyz for r in records], dtype=torch.float64)
    t = torch.tensor([r.t_cam_obj_m for r in records], dtype=torch.float64)
    return keypoint_box(*speedplus_label_to_pose(q, t), root.camera)


def with_labels(
    poses: PosePredictions, records: Sequence[SampleRecord], root: SpeedPlusRoot, model: PaidViT
) -> DomainPredictions:
    """Label-free ``poses`` of ``records`` (same order) with their labels: the label pose,
    the pose-head residual against the targets of the crop used, the box IoU."""
    q_gt = torch.tensor([r.q_wxyz for r in records], dtype=torch.float64)
    t_gt = torch.tensor([r.t_cam_obj_m for r in records], dtype=torch.float64)
    R_gt, _ = speedplus_label_to_pose(q_gt, t_gt)
    B = len(records)
    K, dist = root.camera.K.expand(B, 3, 3), root.camera.dist.expand(B, 5)
    crops = torch.from_numpy(poses.crops)
    U, r6d = encode_pose(R_gt, t_gt, K, dist, crops, model.depth_ref_m, model.rotation_target)
    boxes = torch.from_numpy(poses.boxes)
    return DomainPredictions(
        domain=poses.domain,
        filenames=list(poses.filenames),
        entries=np.array([r.entry for r in records], dtype=np.int64),
        q_pred=poses.q_pred,
        t_pred=poses.t_pred,
        q_gt=q_gt.numpy(),
        t_gt=t_gt.numpy(),
        residual=poses.pose - torch.cat((U, r6d), dim=-1).numpy(),
        logvar=poses.logvar,
        box_iou=box_iou(boxes, keypoint_boxes(records, root)).numpy(),
        box_source=poses.box_source,
    )
