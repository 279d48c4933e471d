"""L_orth: the structure and illumination streams should be orthogonal, token by token.

Conventions: docs/conventions.md §7.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor

COS_EPS = 1e-6
"""Norm floor of the cosine (a zero token counts as orthogonal)."""


def orth_loss(tokens_s: Tensor, tokens_l: Tensor) -> Tensor:
    """Mean over all M = B·(1+N) token pairs of ``|cos(S_i, l_i)|``; inputs ``(B, 1+N, C)``."""
    return F.cosine_similarity(tokens_s, tokens_l, dim=-1, eps=COS_EPS).abs().mean()
