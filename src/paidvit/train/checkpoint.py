"""Self-describing, atomically written training checkpoints.

A checkpoint is one ``torch.save`` file holding only tensors and plain containers, so it
loads with ``torch.load(weights_only=True)`` (no code runs on load):

=================  ============================================================
key                what
=================  ============================================================
format, version    ``"paidvit-checkpoint"`` and :data:`CHECKPOINT_VERSION`
paidvit_version    the package version that wrote it; ``git_sha`` its commit
config             the resolved config tree (:func:`paidvit.config.config_to_dict`)
num_illum_targets  the illumination head's output size
model, ema         state dicts of the model and of its EMA (None without EMA)
optimizer          AdamW state; ``scheduler`` timm's scheduler; ``scaler`` GradScaler
progress           :class:`TrainProgress` as a dict (epoch, step, batch in epoch, ...)
rng                :func:`paidvit.train.runtime.capture_rng_state` of rank 0
metrics            the latest validation summaries
=================  ============================================================

Writes go through :func:`paidvit.files.atomic_output` (a temporary file in the same
folder, fsync, ``os.replace``): a crash or a full disk during the write leaves the
previous file intact.
"""

from __future__ import annotations

import logging
import pickle
import subprocess
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from .. import __version__
from ..config import Config, config_from_dict, config_to_dict, flatten_tree
from ..errors import UserError
from ..files import atomic_output, regular_file

logger = logging.getLogger(__name__)

CHECKPOINT_FORMAT = "paidvit-checkpoint"
CHECKPOINT_VERSION = 1
"""Bumped whenever a checkpoint of the previous version can no longer be read."""


@dataclass
class TrainProgress:
    """Where training stands; everything needed to continue at the same batch.

    Attributes:
        epoch: the current epoch (0-based). batch_in_epoch: batches of it already
            consumed (skipped steps included). step: optimizer updates done.
        best_score: the best validation score so far (lower is better), or None.
        best_step: the step of ``best.pt``. nonfinite_total / nonfinite_in_row: skipped
            steps because of a non-finite loss or gradient, in all and in a row.
    """

    epoch: int = 0
    batch_in_epoch: int = 0
    step: int = 0
    best_score: float | None = None
    best_step: int | None = None
    nonfinite_total: int = 0
    nonfinite_in_row: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainProgress:
        return cls(**data)


def git_sha() -> str | None:
    """The commit of the source tree this package runs from (``+dirty`` if modified), or None."""
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10
        )
        if sha.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here, capture_output=True, text=True, timeout=10,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def atomic_save(obj: Any, path: str | Path) -> None:
    """``torch.save`` through :func:`paidvit.files.atomic_output`: a temporary file beside
    ``path``, fsync, rename. A failure leaves an existing ``path`` intact; a full disk or
    any other write failure is an :class:`~paidvit.files.OutputError` (``torch.save``'s
    own ``RuntimeError`` carries no reason)."""
    with atomic_output(path) as f:
        torch.save(obj, f)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a paidvit checkpoint on the CPU with ``weights_only=True``.

    Raises :class:`UserError` for a missing file, a file that is not a paidvit
    checkpoint, or one written in an incompatible checkpoint format.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoints" / "last.pt"
    regular_file(path, "checkpoint", missing="checkpoint not found")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except (
        pickle.UnpicklingError, RuntimeError, EOFError, ValueError, OSError,
        KeyError, IndexError, TypeError,  # the weights-only unpickler on arbitrary bytes
    ) as exc:  # fmt: skip
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserError(f"{path}: not a readable paidvit checkpoint ({first})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise UserError(f"{path}: not a paidvit checkpoint")
    version = ckpt.get("version")
    if version != CHECKPOINT_VERSION:
        raise UserError(
            f"{path}: checkpoint format {version} written by paidvit "
            f"{ckpt.get('paidvit_version')}; this paidvit {__version__} reads format "
            f"{CHECKPOINT_VERSION}"
        )
    return ckpt


def make_checkpoint(
    *,
    cfg_dict: dict[str, Any],
    num_illum_targets: int,
    model: nn.Module,
    ema: nn.Module | None,
    optimizer: torch.optim.Optimizer | None,
    scheduler: Any,
    scaler: torch.amp.GradScaler | None,
    progress: TrainProgress,
    rng: dict[str, Any] | None,
    metrics: dict[str, Any] | None = None,
    sha: str | None = None,
) -> dict[str, Any]:
    """The checkpoint dict (see the module docstring); ``model``/``ema`` are unwrapped modules."""
    return {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "paidvit_version": __version__,
        "git_sha": sha,
        "config": cfg_dict,
        "num_illum_targets": int(num_illum_targets),
        "model": model.state_dict(),
        "ema": None if ema is None else ema.state_dict(),
        "optimizer": None if optimizer is None else optimizer.state_dict(),
        "scheduler": None if scheduler is None else scheduler.state_dict(),
        "scaler": None if scaler is None else scaler.state_dict(),
        "progress": progress.to_dict(),
        "rng": rng,
        "metrics": metrics or {},
    }


FREE_ON_RESUME: tuple[str, ...] = (
    "model.backbone.pretrained", "model.backbone.weights", "model.backbone.drop_path_rate",
    "model.backbone.grad_checkpointing", "model.pose_head.dropout", "model.spm.p",
    "model.spm.beta",
)  # fmt: skip
"""Model keys a resumed run may change (initialisation and training-time regularisation);
any other ``model.*`` key defines the weights or what they mean."""


def model_config_changes(stored: dict[str, Any], cfg: Config) -> list[str]:
    """``key: old → new`` for each ``model.*`` key (not :data:`FREE_ON_RESUME`) that ``cfg``
    changes from a checkpoint's stored config tree."""
    old = flatten_tree(stored.get("model") or {}, "model.")
    new = flatten_tree(config_to_dict(cfg)["model"], "model.")
    return [f"{k}: {old.get(k)!r} → {new[k]!r}" for k in new
            if k not in FREE_ON_RESUME and old.get(k) != new[k]]  # fmt: skip


def load_weights(module: nn.Module, state: Any, what: str) -> None:
    """``module.load_state_dict(state)`` with one-line errors: :class:`UserError` (``what``
    names the weights) for a non-tensor entry, non-finite values, or keys and shapes that
    do not fit the module (another architecture)."""
    if not isinstance(state, dict) or not all(torch.is_tensor(t) for t in state.values()):
        raise UserError(f"{what} are not a state dict of tensors")
    expected = module.state_dict()
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    reshaped = [k for k in expected if k in state and state[k].shape != expected[k].shape]
    if missing or unexpected or reshaped:
        parts = [f"{len(names)} {kind} (first {names[0]!r})" for kind, names in
                 (("missing", missing), ("unexpected", unexpected),
                  ("of another shape", reshaped)) if names]  # fmt: skip
        listed = ", ".join(parts)
        raise UserError(f"{what} do not fit the model the config builds (another "
                        f"architecture?): {listed} of {len(expected)} tensors")  # fmt: skip
    broken = [k for k, t in state.items() if t.is_floating_point() and not torch.isfinite(t).all()]
    if broken:
        raise UserError(f"{what} hold non-finite values ({len(broken)} of {len(state)} "
                        f"tensors, first {broken[0]!r}): the checkpoint is unusable")  # fmt: skip
    module.load_state_dict(state)


def require_model_keys(ckpt: dict[str, Any], path: str | Path) -> dict[str, Any]:
    """``ckpt`` if it holds what rebuilding its model needs; :class:`UserError` otherwise."""
    missing = [k for k in ("config", "num_illum_targets", "model") if k not in ckpt]
    if missing:
        raise UserError(f"{path}: not a paidvit training checkpoint (no {', '.join(missing)})")
    return ckpt


def load_model_from_checkpoint(
    path: str | Path, use_ema: bool = True, device: str | torch.device = "cpu"
) -> tuple[nn.Module, Config, dict[str, Any]]:
    """Rebuild the model of a checkpoint in eval mode on ``device``.

    Args:
        path: a checkpoint file, or a run folder (its ``checkpoints/last.pt``).
        use_ema: load the EMA weights when the checkpoint has them (the paper evaluates
            EMA weights), else the raw weights.

    Returns:
        ``(model, cfg, extra)``; ``extra`` holds ``progress``, ``metrics``,
        ``paidvit_version``, ``git_sha``, ``adapted`` (the record of ``paidvit adapt``,
        None for a trained checkpoint), ``num_illum_targets`` and ``weights`` (``"ema"``
        or ``"model"``).
    """
    from ..models import build_model, without_pretrained_weights

    ckpt = require_model_keys(load_checkpoint(path), path)
    cfg = config_from_dict(ckpt["config"], f"{path}: stored config")
    # the checkpoint holds every weight: no pretrained file is read or downloaded
    model = build_model(without_pretrained_weights(cfg.model), ckpt["num_illum_targets"])
    weights = "ema" if use_ema and ckpt.get("ema") is not None else "model"
    load_weights(model, ckpt[weights], f"{path}: the {weights} weights")
    model.to(device).eval()
    keys = ("progress", "metrics", "paidvit_version", "git_sha", "adapted")
    extra = {key: ckpt.get(key) for key in keys}
    extra.update(num_illum_targets=ckpt["num_illum_targets"], weights=weights)
    return model, cfg, extra
