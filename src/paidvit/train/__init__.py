"""Training at scale: the loop, optimisation protocol, EMA, checkpoints, DDP, logs.

Public API (imported lazily, so that ``paidvit --help`` does not load torch)::

    from paidvit.train import train, load_checkpoint, load_model_from_checkpoint
    result = train(cfg, "runs/g3")                 # alone or under torchrun
    model, cfg, extra = load_model_from_checkpoint("runs/g3/checkpoints/best.pt")
    pred = predict_split(model, loader, "synthetic/validation", entries, device)

Modules: :mod:`~paidvit.train.loop` (``train``), :mod:`~paidvit.train.trainer` (the
loop), :mod:`~paidvit.train.optim` (AdamW groups, LR rule, schedule, EMA),
:mod:`~paidvit.train.checkpoint`, :mod:`~paidvit.train.distributed`,
:mod:`~paidvit.train.validate`, :mod:`~paidvit.train.faults`,
:mod:`~paidvit.train.run_dir`, :mod:`~paidvit.train.runtime`, :mod:`~paidvit.train.data_setup`,
:mod:`~paidvit.train.progress`, :mod:`~paidvit.train.cli` (``paidvit train``).
"""

from __future__ import annotations

from ..lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "train": "loop",
    "TrainResult": "loop",
    "Trainer": "trainer",
    "TrainProgress": "checkpoint",
    "load_checkpoint": "checkpoint",
    "load_model_from_checkpoint": "checkpoint",
    "predict_split": "validate",
    "score_summary": "validate",
    "TrainingDiverged": "faults",
}

__all__ = sorted(_EXPORTS)
__getattr__ = lazy_exports(__name__, _EXPORTS)
