"""Poses without labels: images, label-free boxes, the model (what ``paidvit submit`` runs).

:func:`predict_unlabelled` lists a domain's images from its folder
(:func:`paidvit.data.unlabelled.list_domain_images`, never the label file), takes their
boxes from a label-free :mod:`box source <paidvit.eval.boxes>` (the model's two-pass
``mask`` localisation or a user's boxes ``file``), crops ``crop_from_box(box, data.pad)``
and predicts the pose (:func:`paidvit.inference.estimate_poses`, pass 2 of the
raw-image path). :func:`predict_poses` does the same for any records with ``domain``,
``filename`` and ``image_path``; the evaluation runner adds the labels afterwards.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..config import Config
from ..data import SpeedPlusRoot
from ..data.speedplus import Camera
from ..data.unlabelled import images_folder, list_domain_images
from ..geometry import rotmat_to_quat
from ..models import PaidViT
from .boxes import BoxSource, label_free_source

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvalSettings:
    """How to run: device, batch size, data workers, progress bar, and K of the test-time
    rotation ensemble of pass 2 (``tta``, :mod:`paidvit.inference.tta`; 1 = none)."""

    device: torch.device
    batch_size: int
    num_workers: int = 0
    progress: bool = True
    tta: int = 1


@dataclass
class PosePredictions:
    """Poses of the N images of one domain, predicted without labels.

    Attributes:
        domain: canonical split name. filenames: N image file names.
        box_source: the source of the boxes (``mask``, ``file``, …).
        boxes: ``(N, 4)`` the boxes, full-image pixels; crops: ``(N, 3)`` the crops.
        pose: ``(N, 9)`` pose-head outputs; logvar: ``(N, 9)`` their log-variances or None.
        q_pred: ``(N, 4)`` wxyz; t_pred: ``(N, 3)`` ``t_cam_obj`` metres.
    """

    domain: str
    filenames: list[str]
    box_source: str
    boxes: np.ndarray
    crops: np.ndarray
    pose: np.ndarray
    logvar: np.ndarray | None
    q_pred: np.ndarray
    t_pred: np.ndarray

    def __len__(self) -> int:
        return len(self.filenames)


def _concat(parts: list[PosePredictions]) -> PosePredictions:
    def cat(name: str) -> np.ndarray | None:
        arrays = [getattr(p, name) for p in parts]
        return None if any(a is None for a in arrays) else np.concatenate(arrays)

    first = parts[0]
    return PosePredictions(
        domain=first.domain, filenames=[f for p in parts for f in p.filenames],
        box_source=first.box_source, boxes=cat("boxes"), crops=cat("crops"), pose=cat("pose"),
        logvar=cat("logvar"), q_pred=cat("q_pred"), t_pred=cat("t_pred"),
    )  # type: ignore[arg-type]  # fmt: skip


def _predict_batch(model, cfg, camera, domain, records, box_source, tta) -> PosePredictions:
    from ..inference import InputSpec, estimate_poses
    from ..inference.images import read_image

    grays = [read_image(r.image_path) for r in records]  # (H, W) float32 in [0, 1]
    boxes = box_source.boxes(records, grays).to(torch.float64)  # (B, 4)
    est = estimate_poses(model, grays, boxes, camera.K[None], camera.dist[None],
                         InputSpec.from_model_config(cfg.model), pad=cfg.data.pad,
                         tta=tta)  # fmt: skip
    return PosePredictions(
        domain=domain, filenames=[r.filename for r in records], box_source=box_source.name,
        boxes=est.boxes.numpy(), crops=est.crops.numpy(), pose=est.pose.numpy(),
        logvar=None if est.pose_logvar is None else est.pose_logvar.numpy(),
        q_pred=rotmat_to_quat(est.R_cam_obj).numpy(), t_pred=est.t_cam_obj.numpy(),
    )  # fmt: skip


def predict_poses(
    model: PaidViT,
    cfg: Config,
    camera: Camera,
    domain: str,
    records: Sequence[object],
    box_source: BoxSource,
    settings: EvalSettings,
) -> PosePredictions:
    """Poses of ``records`` (with ``filename`` and ``image_path``) of ``domain``, cropped
    around ``box_source``'s boxes, in batches of ``settings.batch_size``; no labels read."""
    was_training = model.training
    model.eval()
    starts = range(0, len(records), settings.batch_size)
    parts = []
    try:
        for start in tqdm(starts, desc=f"{domain} ({box_source.name} boxes)", unit="batch",
                          disable=not settings.progress):  # fmt: skip
            chunk = records[start : start + settings.batch_size]
            parts.append(
                _predict_batch(model, cfg, camera, domain, chunk, box_source, settings.tta)
            )
    finally:
        model.train(was_training)
    if not parts:
        raise ValueError(f"{domain}: no images")
    return _concat(parts)


def predict_unlabelled(
    model: PaidViT,
    cfg: Config,
    root: SpeedPlusRoot,
    domains: Sequence[str],
    settings: EvalSettings,
    source: str = "mask",
    boxes_file: str | Path | None = None,
) -> list[PosePredictions]:
    """Label-free poses of every image of ``domains`` (lightbox, sunlamp) of ``root``.

    ``source``: ``mask`` (the model's two-pass localisation) or ``file`` (``boxes_file``,
    validated against exactly these images). No label file is opened.
    """
    listings = {d: list_domain_images(root, d) for d in domains}
    names = {d: [r.filename for r in recs] for d, recs in listings.items()}
    folders = {d: str(images_folder(root, d)) for d in domains}
    box_source = label_free_source(source, model, cfg, names, root.camera,
                                   boxes_file, folders)  # fmt: skip
    out = [predict_poses(model, cfg, root.camera, d, recs, box_source, settings)
           for d, recs in listings.items()]  # fmt: skip
    missed = getattr(box_source, "missed", 0)
    if missed:
        logger.warning("the mask head found no target in %d image(s): their poses come from "
                       "the whole-image crop", missed)  # fmt: skip
    return out
