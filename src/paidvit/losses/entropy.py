"""L_ent: the binary entropy of the mask head's per-pixel probabilities (label-free).

Conventions: docs/conventions.md §7. The term of ``paidvit adapt``'s objective that
needs a mask head (SPNv2's online domain refinement minimises it alone).
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor


def mask_entropy(logits: Tensor) -> Tensor:
    """Mean over images and pixels of ``−p log p − (1 − p) log(1 − p)``, ``p = σ(logits)``.

    ``logits`` ``(B, 1, Hm, Wm)``; nats, in ``[0, log 2]``. Written with softplus
    (``−log p = softplus(−z)``, ``−log(1 − p) = softplus(z)``), finite for any logit.
    """
    p = logits.sigmoid()
    return (p * F.softplus(-logits) + (1 - p) * F.softplus(logits)).mean()
