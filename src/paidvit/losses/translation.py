"""L_trans: Smooth-L1 on the recovered camera-frame translation (docs/conventions.md §7)."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor


def translation_loss(t_pred: Tensor, t_gt: Tensor, beta_m: float) -> Tensor:
    """Mean Smooth-L1 over the batch and the 3 components of ``t`` ``(B, 3)``, metres.

    ``beta_m`` is the transition of the Smooth-L1 in metres.
    """
    return F.smooth_l1_loss(t_pred, t_gt, beta=beta_m)
