"""The timm ViT backbone: image → CLS descriptor and patch tokens (docs/conventions.md §6).

A thin wrapper over any timm Vision Transformer with a class token, plain or hybrid
(a CNN stem feeding the ViT blocks, e.g. ``vit_tiny_r_s16_p8_224``). Register tokens are
supported: the CLS token is the first prefix token and the others are dropped.
Weights come from :func:`~paidvit.models.pretrained.resolve_weights`: a local
``.safetensors``/``.pth`` file (``weights``), timm's pretrained weights of the tagged name
(``pretrained``: the hub cache, or one download; never a wait on an unreachable hub),
or none (random init); timm's own checkpoint filter resamples the position embedding
when ``img_size`` differs from the checkpoint's.
"""

from __future__ import annotations

import logging

import torch
from torch import Tensor, nn

from ..config import BackboneConfig
from ..errors import UserError
from .fastpool import use_fast_max_pool
from .pretrained import resolve_weights

logger = logging.getLogger(__name__)


def backbone_mean_std(cfg: BackboneConfig) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The normalisation ``(mean, std)`` (RGB, in [0, 1] units) of the backbone's weights.

    Read from timm's registry of pretrained configs: nothing is built or downloaded.
    """
    import timm

    pretrained_cfg = timm.get_pretrained_cfg(cfg.name)
    if pretrained_cfg is None:
        raise UserError(f"config key 'model.backbone.name': unknown timm model {cfg.name!r}")
    return tuple(pretrained_cfg.mean), tuple(pretrained_cfg.std)


def _load_problem(exc: Exception) -> str:
    """The telling line of a failed state-dict load (timm's first line is only a heading)."""
    lines = [line.strip() for line in str(exc).strip().splitlines() if line.strip()]
    for line in lines:
        if line.startswith(("size mismatch", "Missing key", "Unexpected key")):
            return line.rstrip(".")
    return lines[0] if lines else type(exc).__name__


def _create_timm_model(cfg: BackboneConfig) -> nn.Module:
    """``timm.create_model`` from the weights :func:`resolve_weights` picks; errors as one line."""
    import timm

    if not timm.is_model(cfg.name):
        raise UserError(f"config key 'model.backbone.name': unknown timm model {cfg.name!r}")
    path = resolve_weights(cfg)
    kwargs = dict(img_size=cfg.img_size, num_classes=0, drop_path_rate=cfg.drop_path_rate)
    kwargs.update({k: v for k, v in (("patch_size", cfg.patch_size), ("depth", cfg.depth))
                   if v is not None})  # fmt: skip
    if path is not None:  # timm's own filter resamples the position embedding to img_size
        kwargs.update(pretrained=True, pretrained_cfg_overlay=dict(file=str(path)))
    try:
        model = timm.create_model(cfg.name, **kwargs)
    except (RuntimeError, KeyError, ValueError, OSError) as exc:
        if path is None:
            raise
        raise UserError(
            f"model.backbone: cannot load {cfg.name} weights from {path}: {_load_problem(exc)} "
            "(a timm state dict of this architecture is needed; model.backbone.weights=PATH, "
            "or model.backbone.pretrained=false for random init)"
        ) from None
    if path is not None:
        logger.info("loaded %s weights from %s", cfg.name, path)
    return model


class VitBackbone(nn.Module):
    """timm ViT → ``f_cls (B, C)`` and ``F_patch (B, N, C)``, N = grid_h × grid_w.

    Attributes:
        embed_dim: C. grid_size: ``(grid_h, grid_w)`` patch grid of the input.
        patch_size: the effective stride in input pixels (img_size / grid; for hybrid
            models the CNN stem's stride times the patch size).
    """

    def __init__(self, cfg: BackboneConfig) -> None:
        super().__init__()
        self.vit = _create_timm_model(cfg)
        use_fast_max_pool(self.vit)  # a hybrid stem's pool: same results, faster on CPU
        self.num_prefix_tokens = int(getattr(self.vit, "num_prefix_tokens", 0))
        if not getattr(self.vit, "has_class_token", self.num_prefix_tokens > 0):
            raise UserError(
                f"config key 'model.backbone.name': {cfg.name} has no CLS token "
                "(PAID-ViT needs a ViT with a class token)"
            )
        grid = tuple(int(g) for g in self.vit.patch_embed.grid_size)
        self.grid_size: tuple[int, int] = (grid[0], grid[1])
        self.embed_dim: int = int(self.vit.embed_dim)
        self.img_size: int = cfg.img_size
        self.patch_size: int = cfg.img_size // self.grid_size[0]
        if cfg.grad_checkpointing:
            self.vit.set_grad_checkpointing(True)

    @property
    def num_patches(self) -> int:
        return self.grid_size[0] * self.grid_size[1]

    def forward_tokens(self, image: Tensor) -> Tensor:
        """``image (B, 3, H, W)`` → tokens ``(B, 1 + N, C)``: CLS, then the N patches.

        After the ViT's final norm; register tokens (prefix tokens after CLS) are dropped.
        """
        tokens = self.vit.forward_features(image)  # (B, P + N, C)
        if self.num_prefix_tokens == 1:
            return tokens
        return torch.cat((tokens[:, :1], tokens[:, self.num_prefix_tokens :]), dim=1)

    def forward(self, image: Tensor) -> tuple[Tensor, Tensor]:
        """``image (B, 3, H, W)`` → ``(f_cls (B, C), F_patch (B, N, C))`` after the final norm."""
        tokens = self.forward_tokens(image)  # (B, 1 + N, C)
        return tokens[:, 0], tokens[:, 1:]

    def raw_features(self, image: Tensor) -> Tensor:
        """timm's ``forward_features`` ``(B, P + N, C)`` (the benchmark's reference)."""
        return self.vit.forward_features(image)


def count_parameters(module: nn.Module, trainable_only: bool = True) -> int:
    """Number of (trainable) parameters of a module."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)
