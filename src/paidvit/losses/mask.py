"""L_mask: BCE + Dice on the coarse mask logits (docs/conventions.md §7)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

DICE_EPS = 1.0
"""Additive smoothing of the soft Dice (counts in mask pixels): an empty mask predicted
empty scores 0 and the gradient stays finite."""


def mask_loss(logits: Tensor, mask: Tensor, has_mask: Tensor) -> Tensor:
    """Mean over images with a mask of ``BCE(logits, M) + (1 − Dice(σ(logits), M))``.

    Args:
        logits: ``(B, 1, Hm, Wm)``; mask: ``(B, 1, Hm, Wm)`` in {0, 1};
        has_mask: ``(B,)`` bool — images without a mask do not contribute.
    Returns 0 (connected to the graph) when no image in the batch has a mask.
    """
    if logits.shape != mask.shape:
        raise ValueError(f"mask logits {tuple(logits.shape)} and masks {tuple(mask.shape)} differ")
    weight = has_mask.to(logits.dtype)  # (B,)
    bce = F.binary_cross_entropy_with_logits(logits, mask, reduction="none").flatten(1).mean(1)
    prob = torch.sigmoid(logits).flatten(1)  # (B, Hm·Wm)
    m = mask.flatten(1)
    dice = (2 * (prob * m).sum(1) + DICE_EPS) / (prob.sum(1) + m.sum(1) + DICE_EPS)  # (B,)
    per_image = bce + (1 - dice)
    return (per_image * weight).sum() / weight.sum().clamp_min(1.0)
