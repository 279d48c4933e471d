"""Evaluation: per-domain tables, Kelvins submissions, the HTML report, the ablation table.

Modules (imported on first use, so ``paidvit --help`` stays quick):

* :mod:`~paidvit.eval.predictions` — :class:`DomainPredictions` (per-image poses of one
  domain), their scores under the domain's protocol, ``predictions.csv``.
* :mod:`~paidvit.eval.tables` — per-domain E_t, E_R, S_t, S_R, S_pose with thresholds
  on and off; ``metrics.json`` and ``metrics.md``.
* :mod:`~paidvit.eval.kelvins` — Kelvins submission writer and strict reader.
* :mod:`~paidvit.eval.boxes` — box sources: ``truth`` (oracle), ``mask`` (the model's
  two-pass localisation), ``file`` (:mod:`~paidvit.eval.boxes_file`, a user's boxes).
* :mod:`~paidvit.eval.unlabelled` — label-free poses of a domain's images (``submit``).
* :mod:`~paidvit.eval.runner` — a model's predictions on a labelled domain, per box source.
* :mod:`~paidvit.eval.figures`, :mod:`~paidvit.eval.gradcam`, :mod:`~paidvit.eval.report`
  — matplotlib figures, Grad-CAM of the pose output, the offline HTML report.
* :mod:`~paidvit.eval.ablation` — the cumulative ablation table over G0..G3 runs.
* :mod:`~paidvit.eval.cli` — ``paidvit evaluate | submit | score | report | ablate``.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    "DomainPredictions": "predictions",
    "read_predictions_csv": "predictions",
    "write_predictions_csv": "predictions",
    "results_table": "tables",
    "to_markdown": "tables",
    "write_tables": "tables",
    "read_table": "tables",
    "read_submission": "kelvins",
    "write_submission": "kelvins",
    "BoxSource": "boxes",
    "label_free_source": "boxes",
    "read_boxes_file": "boxes_file",
    "EvalSettings": "unlabelled",
    "PosePredictions": "unlabelled",
    "predict_unlabelled": "unlabelled",
    "predict_poses": "unlabelled",
    "predict_domain": "runner",
    "pose_gradcam": "gradcam",
    "build_report": "report",
    "run_ablation": "ablation",
    "ablation_markdown": "ablation",
    "evaluate_checkpoint": "evaluation",
    "EvalOptions": "evaluation",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
