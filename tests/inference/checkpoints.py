"""Tiny random-init checkpoints for the inference and export tests."""

from __future__ import annotations

from pathlib import Path

from tests.checkpoints import CONFIGS, write_random_checkpoint

__all__ = ["CONFIGS", "write_checkpoint"]

TINY = (
    "model.backbone.name=vit_tiny_patch16_224",
    "model.backbone.pretrained=false",
    "model.backbone.img_size=64",
    "model.pose_head.hidden_dim=64",
)
"""ViT-Ti/16 at 64 px with a small pose head."""


def write_checkpoint(
    path: Path,
    config: str = "tiny.yaml",
    overrides: tuple[str, ...] = (),
    mask_logit_bias: float | None = None,
    seed: int = 0,
) -> Path:
    """A checkpoint of a random-init model of ``configs/<config>`` + :data:`TINY`.

    ``mask_logit_bias``: see :func:`tests.checkpoints.write_random_checkpoint`.
    """
    return write_random_checkpoint(
        path, config, (*TINY, *overrides), seed=seed, mask_logit_bias=mask_logit_bias
    )
