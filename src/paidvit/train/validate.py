"""Validation: the model's poses on a split and the official score (docs/conventions.md §9).

:func:`predict_split` runs a model (the EMA weights during training) over a loader of
test crops and returns a :class:`~paidvit.eval.predictions.DomainPredictions`;
:func:`score_summary` turns it into the numbers the trainer logs and keeps the best
checkpoint by. With several processes every rank predicts its shard and
:func:`gather_predictions` assembles the split (each image once, in dataset order).
Thresholds follow the domain's protocol: off on synthetic validation, on for lightbox
and sunlamp.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import torch
from torch import nn

from ..data.batch import PoseBatch
from ..eval.predictions import DomainPredictions, concat_predictions, official_thresholds
from ..geometry import rotmat_to_quat
from ..inference.tta import RotationEnsemble
from .distributed import DistEnv, all_gather_objects
from .runtime import autocast, preserved_rng_state


def _to_numpy(x: torch.Tensor) -> np.ndarray:
    return x.detach().to(torch.float64).cpu().numpy()


@torch.no_grad()
def predict_batch(
    model: nn.Module,
    batch: PoseBatch,
    domain: str,
    entries: np.ndarray,
    amp_dtype: torch.dtype | None = None,
    ensemble: RotationEnsemble | None = None,
) -> DomainPredictions:
    """Poses of one batch's plain view (model in eval mode; recovery in float64).

    ``entries`` ``(B,)``: the label-file entry of each sample (for the predictions file).
    ``ensemble``: a test-time rotation ensemble (:mod:`paidvit.inference.tta`) or None.
    """
    view = batch.plain
    device = view.image.device
    x = view.image if ensemble is None else ensemble.inputs(view.image)
    with autocast(device, amp_dtype):
        out = model(x, with_mask=False, with_aux=False)
    pose = out.pose.to(torch.float64)  # (B, 9) or (B·K, 9)
    logvar = None if out.pose_logvar is None else out.pose_logvar.to(torch.float64)
    K, dist, crops = view.K.double(), view.dist.double(), view.crop.double()
    if ensemble is None:
        R, t = model.recover(pose, K, dist, crops)
    else:
        combined = ensemble.combine(model, pose, logvar, K, dist, crops)
        R, t, pose, logvar = (
            combined.R_cam_obj,
            combined.t_cam_obj,
            combined.pose,
            combined.pose_logvar,
        )
    target = torch.cat((view.U, view.r6d), dim=-1).double()  # (B, 9)
    return DomainPredictions(
        domain=domain,
        filenames=list(batch.filenames or [""] * pose.shape[0]),
        entries=np.asarray(entries, dtype=np.int64),
        q_pred=_to_numpy(rotmat_to_quat(R)),
        t_pred=_to_numpy(t),
        q_gt=_to_numpy(rotmat_to_quat(view.R_cam_obj.double())),
        t_gt=_to_numpy(view.t_cam_obj),
        residual=_to_numpy(pose - target),
        logvar=None if logvar is None else _to_numpy(logvar),
    )


def predict_split(
    model: nn.Module,
    batches: Iterable[PoseBatch],
    domain: str,
    entry_of_index: list[int] | np.ndarray,
    device: torch.device,
    amp_dtype: torch.dtype | None = None,
    ensemble: RotationEnsemble | None = None,
) -> DomainPredictions | None:
    """Predictions for every batch of ``batches`` (e.g. a test-mode loader of ``domain``).

    Args:
        model: a PAID-ViT (unwrapped); it is put in eval mode and restored afterwards.
        entry_of_index: dataset index → label-file entry.
        device: where the batches go; amp_dtype: autocast dtype or None (fp32).
        ensemble: a test-time rotation ensemble or None (the plain path).

    Returns:
        the predictions in loader order (None for an empty loader). Global RNG states
        are left untouched, so validation does not change the training that follows.
    """
    was_training = model.training
    model.eval()
    entry_of_index = np.asarray(entry_of_index, dtype=np.int64)
    parts = []
    try:
        with preserved_rng_state():
            for batch in batches:
                batch = batch.to(device, non_blocking=True)
                index = batch.index.cpu().numpy()
                parts.append(
                    predict_batch(model, batch, domain, entry_of_index[index], amp_dtype, ensemble)
                )
    finally:
        model.train(was_training)
    return concat_predictions(parts) if parts else None


def gather_predictions(env: DistEnv, local: DomainPredictions | None) -> DomainPredictions | None:
    """Every rank's shard assembled on every rank: one row per entry, in entry order.

    Duplicates (the padding of a distributed sampler) are dropped.
    """
    parts = [p for p in all_gather_objects(env, local) if p is not None]
    if not parts:
        return None
    merged = concat_predictions(parts)
    _, first = np.unique(merged.entries, return_index=True)
    return _select(merged, first)


def _select(pred: DomainPredictions, rows: np.ndarray) -> DomainPredictions:
    def pick(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else a[rows]

    return DomainPredictions(
        domain=pred.domain,
        filenames=[pred.filenames[i] for i in rows],
        entries=pred.entries[rows],
        q_pred=pred.q_pred[rows], t_pred=pred.t_pred[rows],
        q_gt=pred.q_gt[rows], t_gt=pred.t_gt[rows],
        residual=pick(pred.residual), logvar=pick(pred.logvar), box_iou=pick(pred.box_iou),
    )  # fmt: skip


def score_summary(pred: DomainPredictions) -> dict[str, float]:
    """The domain's summary (``score_mean`` is the official score) under its protocol.

    Adds ``thresholds`` (1.0 when the official zeroing applied, else 0.0).
    """
    summary = pred.scores().summary()
    summary["thresholds"] = float(official_thresholds(pred.domain))
    return summary
