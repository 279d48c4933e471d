"""Grad-CAM of the pose output on the ViT backbone (pytorch-grad-cam with a ViT reshape).

The target layer is the first LayerNorm of the backbone's last transformer block (the
usual choice for ViTs: its output still has one token per patch, and the gradients of
the pose reach it through the last attention). The reshape transform drops the prefix
tokens and lays the patch tokens out on the patch grid, ``(B, N, C) → (B, C, gh, gw)``.

A regression output has no class, so the target of one map is one pose-head output
``pose[:, i]`` (``[Ux, Uy, Uz, r6d]``); Grad-CAM keeps the regions whose activation
increases it. :func:`pose_gradcam` averages the per-output maps (each scaled to [0, 1]
by the library) over the requested outputs, all outputs by default, computing every
output's map in one batched forward and backward pass.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from torch import Tensor, nn

from ..models import POSE_DIM, PaidViT


class PoseOutput(nn.Module):
    """``image (B, 3, H, W) → pose (B, 9)``: the model seen as a plain tensor function."""

    def __init__(self, model: PaidViT) -> None:
        super().__init__()
        self.model = model

    def forward(self, image: Tensor) -> Tensor:
        return self.model(image, with_mask=False, with_aux=False).pose


class PoseComponentTarget:
    """Grad-CAM target: output ``index`` of one image's pose vector ``(9,)``."""

    def __init__(self, index: int) -> None:
        self.index = index

    def __call__(self, model_output: Tensor) -> Tensor:
        return model_output[..., self.index]


def vit_reshape_transform(num_prefix_tokens: int, grid_size: tuple[int, int]):
    """The reshape of ViT tokens ``(B, P + N, C)`` into a feature map ``(B, C, gh, gw)``."""
    gh, gw = grid_size

    def reshape(tokens: Tensor) -> Tensor:
        patches = tokens[:, num_prefix_tokens:]  # (B, N, C)
        B, N, C = patches.shape
        return patches.reshape(B, gh, gw, C).permute(0, 3, 1, 2)  # (B, C, gh, gw)

    return reshape


def pose_gradcam(
    model: PaidViT, image: Tensor, components: Sequence[int] | None = None
) -> np.ndarray:
    """Grad-CAM maps ``(B, H, W)`` in [0, 1] of the pose output for crops ``image (B, 3, H, W)``.

    ``components``: indices into the 9 pose outputs to average over (default: all 9).
    The model is left in eval mode; its parameters' gradients are not touched.
    """
    from pytorch_grad_cam import GradCAM

    components = list(range(POSE_DIM)) if components is None else list(components)
    B = image.shape[0]
    backbone = model.backbone
    reshape = vit_reshape_transform(backbone.num_prefix_tokens, backbone.grid_size)
    was_training = model.training
    grads_before = [p.grad for p in model.parameters()]
    try:
        cam = GradCAM(PoseOutput(model), [backbone.vit.blocks[-1].norm1], reshape_transform=reshape)
        with cam:
            tiled = image.detach().repeat_interleave(len(components), dim=0)  # (B·k, 3, H, W)
            targets = [PoseComponentTarget(i) for _ in range(B) for i in components]
            maps = cam(input_tensor=tiled, targets=targets)  # (B·k, H, W)
    finally:
        model.train(was_training)
        for p, g in zip(model.parameters(), grads_before, strict=True):
            p.grad = g
    maps = np.nan_to_num(np.asarray(maps, dtype=np.float32), nan=0.0)
    return maps.reshape(B, len(components), *maps.shape[1:]).mean(axis=1)  # (B, H, W)
