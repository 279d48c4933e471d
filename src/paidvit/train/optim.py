"""The paper's optimisation protocol: AdamW with weight-decay groups, √-scaled LR, warm-up
then cosine (timm's scheduler, stepped per optimizer update), and EMA weights (timm).

* LR = ``base_lr × √(global batch / 32)``.
* No weight decay on 1-D parameters (norms, biases), position embeddings and tokens
  (CLS, register, distillation, mask tokens), nor on names a module lists in its
  ``no_weight_decay()`` (timm's convention).
* The schedule is a pure function of the number of completed updates: resuming only
  needs the step counter.
"""

from __future__ import annotations

import math

import torch
from timm.optim import param_groups_weight_decay
from timm.scheduler import CosineLRScheduler
from timm.utils import ModelEmaV3
from torch import nn

from ..config import TrainConfig

NO_DECAY_PATTERNS: tuple[str, ...] = ("*pos_embed", "*token", "*tokens")
"""fnmatch patterns of parameter names without weight decay (besides every 1-D tensor)."""


def scaled_lr(base_lr: float, global_batch: int) -> float:
    """The square-root LR scaling rule: ``base_lr × √(global_batch / 32)``."""
    if global_batch <= 0:
        raise ValueError(f"global batch must be positive, got {global_batch}")
    return base_lr * math.sqrt(global_batch / 32.0)


def no_weight_decay_names(model: nn.Module) -> list[str]:
    """Full parameter names listed by submodules' ``no_weight_decay()``, plus the patterns."""
    names: list[str] = list(NO_DECAY_PATTERNS)
    for prefix, module in model.named_modules():
        hook = getattr(module, "no_weight_decay", None)
        if callable(hook):
            dot = f"{prefix}." if prefix else ""
            names.extend(f"{dot}{name}" for name in hook())
    return names


def build_optimizer(model: nn.Module, cfg: TrainConfig, lr: float) -> torch.optim.AdamW:
    """AdamW over two groups (with and without weight decay) at learning rate ``lr``."""
    groups = param_groups_weight_decay(
        model, weight_decay=cfg.weight_decay, no_weight_decay_list=no_weight_decay_names(model)
    )
    return torch.optim.AdamW(groups, lr=lr, betas=(0.9, 0.999))


def build_scheduler(
    optimizer: torch.optim.Optimizer, cfg: TrainConfig, total_steps: int, steps_per_epoch: int
) -> CosineLRScheduler:
    """Linear warm-up over ``warmup_epochs`` (at most half the run) then cosine to
    ``min_lr_ratio × lr`` at ``total_steps``.

    Call ``scheduler.step_update(step + 1)`` before update number ``step + 1`` (step =
    updates done so far): the first update gets ``lr / warmup_steps``, the last
    ``min_lr_ratio × lr``.
    """
    lr = optimizer.param_groups[0]["lr"]
    warmup = min(round(cfg.warmup_epochs * steps_per_epoch), total_steps // 2)
    return CosineLRScheduler(
        optimizer,
        t_initial=max(total_steps - warmup, 2),  # timm warns that 1 is no schedule
        lr_min=lr * cfg.min_lr_ratio,
        warmup_t=warmup,
        warmup_lr_init=0.0,
        warmup_prefix=True,
        t_in_epochs=False,
    )


def build_ema(model: nn.Module, cfg: TrainConfig) -> ModelEmaV3 | None:
    """timm's EMA of the model's parameters and buffers (None when ``train.ema`` is off).

    The EMA copy is kept in float32 on the model's device; every rank updates it
    identically (its weights follow the synchronised model).
    """
    if not cfg.ema:
        return None
    return ModelEmaV3(model, decay=cfg.ema_decay)
