"""L_mid on the intermediate targets ``[Ux, Uy, Uz, r6d]``: Smooth-L1 or Gaussian NLL.

Conventions: docs/conventions.md §7.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def mid_smooth_l1_loss(pose: Tensor, target: Tensor, beta: float) -> Tensor:
    """Smooth-L1 on ``U`` (mean of 3) plus Smooth-L1 on ``r6d`` (mean of 6), batch mean.

    ``pose``, ``target`` ``(B, 9)`` = ``[Ux, Uy, Uz, r6d(6)]``.
    """
    return F.smooth_l1_loss(pose[:, :3], target[:, :3], beta=beta) + F.smooth_l1_loss(
        pose[:, 3:], target[:, 3:], beta=beta
    )


def mid_nll_loss(
    pose: Tensor, logvar: Tensor, target: Tensor, logvar_min: float, logvar_max: float
) -> Tensor:
    """Gaussian NLL ``mean_i[½ exp(−v_i)(y_i − ŷ_i)² + ½ v_i]`` over batch and 9 values.

    Stabiliser: the predicted log-variance ``v`` ``(B, 9)`` is clamped to
    ``[logvar_min, logvar_max]`` before use, which bounds the residual weight
    ``exp(−v) ≤ exp(−logvar_min)`` (no blow-up on a well-fit value) and the pull towards
    huge variances on outliers. Outside the range the gradient to ``v`` is zero while the
    residual keeps its (bounded-weight) gradient. The constant ``½ log 2π`` is omitted.
    """
    v = logvar.clamp(logvar_min, logvar_max)
    return (0.5 * torch.exp(-v) * (target - pose) ** 2 + 0.5 * v).mean()
