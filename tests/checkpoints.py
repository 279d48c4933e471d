"""Random-init checkpoints written with the training package's own writer (shared by tests)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch

from paidvit.config import config_to_dict, load_config
from paidvit.data import ILLUM_TARGET_NAMES
from paidvit.models import build_model, without_pretrained_weights
from paidvit.train.checkpoint import TrainProgress, atomic_save, make_checkpoint

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def write_random_checkpoint(
    path: Path,
    config: str | Path,
    overrides: Sequence[str] = (),
    *,
    seed: int = 0,
    with_ema: bool = False,
    mask_logit_bias: float | None = None,
    step: int = 0,
) -> Path:
    """Write a checkpoint of a random-init model of ``configs/<name of config>`` to ``path``.

    Args:
        config: a config file name (or a path whose name is one) in the repository's configs/.
        overrides: ``key=value`` overrides (e.g. a tiny backbone).
        seed: torch seed of the initialisation.
        with_ema: also store EMA weights: a second, differently initialised model, so the
            two weight sets predict differently.
        mask_logit_bias: replace the mask head's output by this constant logit (+20: the
            whole crop is target), which makes a mask-box pass deterministic untrained.
        step: the training step the checkpoint claims.
    """
    cfg = load_config(CONFIGS / Path(config).name, list(overrides))
    torch.manual_seed(seed)
    model_cfg = without_pretrained_weights(cfg.model)  # random init; the stored config as is
    model = build_model(model_cfg, len(ILLUM_TARGET_NAMES))
    ema = build_model(model_cfg, len(ILLUM_TARGET_NAMES)) if with_ema else None
    if mask_logit_bias is not None:
        with torch.no_grad():
            model.mask_head.out.weight.zero_()
            model.mask_head.out.bias.fill_(mask_logit_bias)
    ckpt = make_checkpoint(
        cfg_dict=config_to_dict(cfg),
        num_illum_targets=len(ILLUM_TARGET_NAMES),
        model=model,
        ema=ema,
        optimizer=None,
        scheduler=None,
        scaler=None,
        progress=TrainProgress(step=step),
        rng=None,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(ckpt, path)
    return path
