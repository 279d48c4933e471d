"""Random-init tiny checkpoints written with the training package's own writer."""

from __future__ import annotations

from pathlib import Path

import torch

from paidvit.config import config_to_dict, load_config
from paidvit.data import ILLUM_TARGET_NAMES
from paidvit.models import build_model
from paidvit.train.checkpoint import TrainProgress, atomic_save, make_checkpoint

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def write_checkpoint(
    path: Path,
    config: str = "tiny.yaml",
    overrides: tuple[str, ...] = (),
    mask_logit_bias: float | None = None,
    seed: int = 0,
) -> Path:
    """A checkpoint of a random-init model of ``configs/<config>`` (tiny backbone at 64 px).

    ``mask_logit_bias`` replaces the mask head's output by a constant logit (e.g. +20: the
    whole crop is target), which makes pass 1 deterministic without training.
    """
    tiny = (
        "model.backbone.name=vit_tiny_patch16_224",
        "model.backbone.img_size=64",
        "model.pose_head.hidden_dim=64",
    )
    cfg = load_config(CONFIGS / config, [*tiny, *overrides])
    torch.manual_seed(seed)
    model = build_model(cfg.model, len(ILLUM_TARGET_NAMES))
    if mask_logit_bias is not None:
        with torch.no_grad():
            model.mask_head.out.weight.zero_()
            model.mask_head.out.bias.fill_(mask_logit_bias)
    ckpt = make_checkpoint(
        cfg_dict=config_to_dict(cfg),
        num_illum_targets=len(ILLUM_TARGET_NAMES),
        model=model,
        ema=None,
        optimizer=None,
        scheduler=None,
        scaler=None,
        progress=TrainProgress(),
        rng=None,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(ckpt, path)
    return path
