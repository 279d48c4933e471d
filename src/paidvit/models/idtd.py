"""IDTD: illumination-disentangled token streams, and PAUP pooling with SPM.

Conventions: docs/conventions.md §6.

* :class:`TokenStreams` — token-wise ``S = MLP_s(x)`` and ``l = MLP_l(x)`` on the CLS
  token and every patch token.
* :class:`PAUP` — precision-aware uncertainty pooling: a query from the CLS descriptor,
  keys and values from the patch descriptors, a per-patch uncertainty head predicting
  ``log σ²_j``, ``α_j = softmax_j(q·k_j/√d − ½ log σ²_j)`` and ``Σ_j α_j v_j``.
* :class:`StochasticPatchMasking` — SPM: in training, Bernoulli(p) patches get ``+β``
  on their log-variance (so PAUP learns not to rely on any single patch).
"""

from __future__ import annotations

import math

import torch
from timm.layers import Mlp
from torch import Tensor, nn


class TokenStreams(nn.Module):
    """``MLP_s`` and ``MLP_l``: token-wise Linear-GELU-Linear MLPs ``(B, T, C) → (B, T, C)``."""

    def __init__(self, dim: int, hidden_ratio: float = 1.0) -> None:
        super().__init__()
        hidden = max(1, round(dim * hidden_ratio))
        self.mlp_s = Mlp(dim, hidden, dim)
        self.mlp_l = Mlp(dim, hidden, dim)

    def structure(self, tokens: Tensor) -> Tensor:
        """Structure stream ``S`` ``(B, T, C)`` of tokens ``(B, T, C)``."""
        return self.mlp_s(tokens)

    def illumination(self, tokens: Tensor) -> Tensor:
        """Illumination stream ``l`` ``(B, T, C)`` of tokens ``(B, T, C)``."""
        return self.mlp_l(tokens)


class StochasticPatchMasking(nn.Module):
    """SPM: ``log σ²_j + m_j β``, ``m_j ~ Bernoulli(p)``, in training mode only.

    In eval mode (or with ``p = 0``) the log-variances pass through unchanged.
    """

    def __init__(self, p: float, beta: float) -> None:
        super().__init__()
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"SPM probability must be in [0, 1], got {p}")
        self.p = p
        self.beta = beta

    def forward(self, patch_logvar: Tensor) -> Tensor:
        """``patch_logvar (B, N)`` → the perturbed log-variances ``(B, N)``."""
        if not self.training or self.p == 0.0:
            return patch_logvar
        mask = torch.rand_like(patch_logvar) < self.p
        return patch_logvar + self.beta * mask.to(patch_logvar.dtype)

    def extra_repr(self) -> str:
        return f"p={self.p}, beta={self.beta}"


class PAUP(nn.Module):
    """Uncertainty-corrected attention pooling of patch descriptors into one vector.

    ``q = W_q s_cls + b_q``, ``k_j = W_k s_j``, ``v_j = W_v s_j + b_v`` (key dim d = C),
    ``α_j = softmax_j(q·k_j/√d − ½ log σ²_j)``, output ``Σ_j α_j v_j`` ``(B, C)``.

    The key has no bias: ``q·b_k`` would be the same for every j and cancel in the
    softmax (a parameter with zero gradient). Computed exactly but cheaply: the logits
    are ``(W_kᵀ q)·s_j/√d``, and since ``Σ_j α_j = 1``, ``Σ_j α_j v_j = W_v(Σ_j α_j s_j) + b_v``.
    No per-patch key or value is materialised, which keeps the inference overhead over
    the bare backbone small.
    """

    def __init__(self, dim: int, spm: StochasticPatchMasking | None = None) -> None:
        super().__init__()
        self.scale = 1.0 / math.sqrt(dim)
        self.q = nn.Linear(dim, dim)
        self.k = nn.Linear(dim, dim, bias=False)
        self.v = nn.Linear(dim, dim)
        self.uncertainty = Mlp(dim, max(1, dim // 4), 1)
        self.spm = spm if spm is not None else nn.Identity()

    def forward(self, cls: Tensor, patches: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Pool ``patches (B, N, C)`` with a query from ``cls (B, C)``.

        Returns:
            pooled ``(B, C)``; ``alpha (B, N)`` (the weights used, after SPM);
            ``patch_logvar (B, N)`` (the uncertainty head's prediction, before SPM).
        """
        q = self.q(cls)  # (B, C)
        qk = q @ self.k.weight  # (B, C): W_kᵀ q
        affinity = (patches @ qk.unsqueeze(-1)).squeeze(-1) * self.scale  # (B, N)
        patch_logvar = self.uncertainty(patches).squeeze(-1)  # (B, N)
        alpha = torch.softmax(affinity - 0.5 * self.spm(patch_logvar), dim=-1)  # (B, N)
        pooled = self.v((alpha.unsqueeze(1) @ patches).squeeze(1))  # (B, C)
        return pooled, alpha, patch_logvar
