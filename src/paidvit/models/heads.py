"""Prediction heads: pose regressor, coarse mask decoder, illumination regressor.

Conventions: docs/conventions.md §6.
"""

from __future__ import annotations

import torch
from timm.layers import Mlp
from torch import Tensor, nn

POSE_DIM = 9
"""Pose head outputs ``[Ux, Uy, Uz, r6d(6)]`` (docs/conventions.md §5)."""
_IDENTITY_R6D = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)


class _PreNormResidual(nn.Module):
    """``x + MLP(LayerNorm(x))`` on ``(B, D)``."""

    def __init__(self, dim: int, dropout: float) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.mlp = Mlp(dim, 2 * dim, dim, drop=dropout)

    def forward(self, x: Tensor) -> Tensor:
        return x + self.mlp(self.norm(x))


class PoseHead(nn.Module):
    """Pre-LayerNorm residual regressor ``z_pose (B, D) → pose (B, 9)`` (+ log-variances).

    Linear projection to ``hidden_dim``, ``blocks`` pre-LN residual MLP blocks, a final
    LayerNorm and a linear output. The output starts near ``U = 0`` (body origin at the
    crop centre, Z = Z_ref) and the identity 6D rotation, so Gram–Schmidt is well posed
    from the first step. With ``nll`` the head also predicts 9 log-variances (init 0).
    """

    def __init__(self, in_dim: int, hidden_dim: int, blocks: int, dropout: float, nll: bool):
        super().__init__()
        self.nll = nll
        self.proj = nn.Linear(in_dim, hidden_dim)
        self.blocks = nn.Sequential(*[_PreNormResidual(hidden_dim, dropout) for _ in range(blocks)])
        self.norm = nn.LayerNorm(hidden_dim)
        self.out = nn.Linear(hidden_dim, POSE_DIM * (2 if nll else 1))
        nn.init.trunc_normal_(self.out.weight, std=0.02)
        with torch.no_grad():
            self.out.bias.zero_()
            self.out.bias[3:POSE_DIM] = torch.tensor(_IDENTITY_R6D)

    def forward(self, z_pose: Tensor) -> tuple[Tensor, Tensor | None]:
        """``z_pose (B, D)`` → ``(pose (B, 9), pose_logvar (B, 9) or None)``."""
        y = self.out(self.norm(self.blocks(self.proj(z_pose))))  # (B, 9 or 18)
        if not self.nll:
            return y, None
        return y[:, :POSE_DIM], y[:, POSE_DIM:]


def _conv_block(c_in: int, c_out: int) -> nn.Sequential:
    """3×3 conv, GroupNorm (no batch statistics, so views never mix), GELU."""
    groups = 8 if c_out % 8 == 0 else 1
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=1, bias=False), nn.GroupNorm(groups, c_out), nn.GELU()
    )


class MaskHead(nn.Module):
    """Coarse mask decoder on the raw patch tokens: ``(B, N, C) → logits (B, 1, 4gh, 4gw)``.

    Reshape to the patch grid, conv block, ×2 bilinear upsampling, conv block, ×2
    upsampling, 1×1 output conv: 56×56 logits for a 14×14 grid (224 input, patch 16).
    """

    def __init__(self, dim: int, channels: int, grid_size: tuple[int, int]) -> None:
        super().__init__()
        self.grid_size = grid_size
        self.block1 = _conv_block(dim, channels)
        self.block2 = _conv_block(channels, channels // 2)
        self.up = nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False)
        self.out = nn.Conv2d(channels // 2, 1, 1)

    def forward(self, patches: Tensor) -> Tensor:
        B, N, C = patches.shape
        gh, gw = self.grid_size
        x = patches.transpose(1, 2).reshape(B, C, gh, gw)  # (B, C, gh, gw)
        x = self.up(self.block1(x))  # (B, ch, 2gh, 2gw)
        x = self.up(self.block2(x))  # (B, ch/2, 4gh, 4gw)
        return self.out(x)  # (B, 1, 4gh, 4gw)


class IllumHead(nn.Module):
    """``Φ_illum``: LayerNorm + MLP on the illumination CLS token ``(B, C) → (B, K)``."""

    def __init__(self, dim: int, num_targets: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.mlp = Mlp(dim, max(1, dim // 2), num_targets)

    def forward(self, l_cls: Tensor) -> Tensor:
        return self.mlp(self.norm(l_cls))
