"""L_illum: Smooth-L1 between Φ_illum(l_cls) and the photometric targets.

Conventions: docs/conventions.md §7.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor


def illum_loss(pred: Tensor, target: Tensor, beta: float) -> Tensor:
    """Mean Smooth-L1 over the batch and the K targets; ``pred``, ``target`` ``(B, K)``."""
    return F.smooth_l1_loss(pred, target, beta=beta)
