"""A faster CPU max pooling, without gradients, for the hybrid backbones' CNN stems.

PyTorch's CPU ``max_pool2d`` on contiguous (NCHW) tensors is a scalar loop: in the lab's
hybrid ViT-Ti at 96 px, the stem's 3×3 / stride-2 pool took 18–23 ms per 16 images,
more than the 7×7 convolution before it (9 ms). Without gradients (the weak teacher's
view in training, validation, evaluation, inference) :class:`FastMaxPool2d` computes the
same maximum as the elementwise maximum of the ``k × k`` strided views, vectorised:
about 4 ms (``benchmarks/bench_stem.py``, docs/benchmarks.md). With gradients it calls
``max_pool2d`` as before: the channels-last kernel and a strided-views autograd function
were both slower there on these shared cores, once the backward pass is counted.
Values are exactly ``max_pool2d``'s (NaN included) on either path.

:func:`use_fast_max_pool` swaps it in for timm's ``MaxPool2dSame`` (the ``same``-padded
pool of the ``*_r_*`` hybrids) and plain ``nn.MaxPool2d`` modules; on CUDA the module
calls ``max_pool2d`` as before.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def _pair(value: int | tuple[int, ...]) -> tuple[int, int]:
    if isinstance(value, int):
        return value, value
    return int(value[0]), int(value[1])


def _same_padding(size: int, kernel: int, stride: int) -> tuple[int, int]:
    """TF-style ``same`` padding (left, right) of one dimension, as timm's ``pad_same``."""
    total = max((-(size // -stride) - 1) * stride + kernel - size, 0)
    return total // 2, total - total // 2


def _max_of_views(x: Tensor, kernel: tuple[int, int], stride: tuple[int, int]) -> Tensor:
    """Max pooling without padding as the elementwise maximum of the strided views."""
    out_h = (x.shape[-2] - kernel[0]) // stride[0] + 1
    out_w = (x.shape[-1] - kernel[1]) // stride[1] + 1
    rows = x[..., 0 : (out_h - 1) * stride[0] + 1 : stride[0], :]
    for i in range(1, kernel[0]):
        rows = torch.maximum(rows, x[..., i : i + (out_h - 1) * stride[0] + 1 : stride[0], :])
    out = rows[..., 0 : (out_w - 1) * stride[1] + 1 : stride[1]]
    for j in range(1, kernel[1]):
        out = torch.maximum(out, rows[..., j : j + (out_w - 1) * stride[1] + 1 : stride[1]])
    return out


class FastMaxPool2d(nn.Module):
    """``max_pool2d`` with ``kernel``, ``stride`` and ``padding`` (ints, or ``"same"``).

    Dilation 1, floor mode, no indices: the configuration of the stems it replaces.
    """

    def __init__(
        self, kernel_size: int | tuple[int, int], stride: int | tuple[int, int],
        padding: int | tuple[int, int] | str = 0,
    ) -> None:  # fmt: skip
        super().__init__()
        self.kernel_size = _pair(kernel_size)
        self.stride = _pair(stride)
        self.padding = padding if padding == "same" else _pair(padding)  # type: ignore[arg-type]

    def extra_repr(self) -> str:
        return f"kernel_size={self.kernel_size}, stride={self.stride}, padding={self.padding!r}"

    def _pad(self, x: Tensor) -> Tensor:
        if self.padding == "same":
            top, bottom = _same_padding(x.shape[-2], self.kernel_size[0], self.stride[0])
            left, right = _same_padding(x.shape[-1], self.kernel_size[1], self.stride[1])
        else:
            (top, left), (bottom, right) = self.padding, self.padding  # type: ignore[misc]
        if top == bottom == left == right == 0:
            return x
        return F.pad(x, (left, right, top, bottom), value=float("-inf"))

    def forward(self, x: Tensor) -> Tensor:
        x = self._pad(x)
        if x.device.type == "cpu" and not (torch.is_grad_enabled() and x.requires_grad):
            return _max_of_views(x, self.kernel_size, self.stride)
        return F.max_pool2d(x, self.kernel_size, self.stride)


def _replacement(module: nn.Module) -> FastMaxPool2d | None:
    """The fast pool equivalent to ``module``, or None where it has no exact one."""
    from timm.layers.pool2d_same import MaxPool2dSame

    if not isinstance(module, nn.MaxPool2d):
        return None
    if module.dilation not in (1, (1, 1)) or module.ceil_mode or module.return_indices:
        return None
    if isinstance(module, MaxPool2dSame):
        return FastMaxPool2d(module.kernel_size, module.stride, "same")
    return FastMaxPool2d(module.kernel_size, module.stride, module.padding)


def use_fast_max_pool(model: nn.Module) -> int:
    """Replace every equivalent max-pool module of ``model`` in place; returns how many."""
    swaps = [(parent, name, new) for parent in model.modules()
             for name, child in parent.named_children()
             if (new := _replacement(child)) is not None]  # fmt: skip
    for parent, name, new in swaps:
        setattr(parent, name, new)
    return len(swaps)
