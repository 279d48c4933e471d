"""Tiny configs and synthetic batches for the model and loss tests."""

from __future__ import annotations

from paidvit.config import Config, load_config
from paidvit.data.batch import PoseBatch
from paidvit.models.synthetic import synthetic_batch

TINY_OVERRIDES = (
    "model.backbone.name=vit_tiny_patch16_224",
    "model.backbone.pretrained=false",
    "model.backbone.img_size=32",
    "model.backbone.drop_path_rate=0.0",
    "model.pose_head.hidden_dim=32",
    "model.pose_head.blocks=1",
    "model.mask_channels=16",
)
"""Make any config CPU-tiny: ViT-Ti/16 at 32×32 (a 2×2 grid), small heads."""
NUM_ILLUM = 5


def tiny_config(path: str | None = "configs/g3.yaml", *extra: str) -> Config:
    return load_config(path, [*TINY_OVERRIDES, *extra])


def make_batch(
    B: int, img_size: int, mask_size: int, seed: int = 0, weak: bool = True, rotated: bool = True
) -> PoseBatch:
    """:func:`synthetic_batch` with :data:`NUM_ILLUM` illumination targets."""
    return synthetic_batch(
        B, img_size=img_size, mask_size=mask_size, num_illum=NUM_ILLUM, seed=seed,
        weak=weak, rotated=rotated,
    )  # fmt: skip
