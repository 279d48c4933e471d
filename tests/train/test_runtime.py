"""Precision and device choices of the trainer."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from paidvit.errors import UserError
from paidvit.models import PaidVitOutput
from paidvit.train.runtime import AutocastForward, resolve_device, resolve_precision


class _Head(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.linear = nn.Linear(8, 9)
        self.seen: list[torch.dtype] = []

    def forward(self, x, with_mask=None):
        pose = self.linear(x)
        self.seen.append(pose.dtype)
        return PaidVitOutput(pose=pose, z_pose=x, alpha=None)


def test_autocast_runs_the_network_in_bf16_and_returns_float32():
    head = _Head()
    wrapped = AutocastForward(head, torch.device("cpu"), torch.bfloat16)
    out = wrapped(torch.randn(4, 8), with_mask=False)
    assert head.seen == [torch.bfloat16], "the network ran under autocast"
    assert out.pose.dtype == torch.float32 and out.z_pose.dtype == torch.float32
    assert out.alpha is None
    out.pose.sum().backward()
    assert head.linear.weight.grad.dtype == torch.float32
    plain = AutocastForward(head, torch.device("cpu"), None)(torch.randn(2, 8))
    assert head.seen[-1] == torch.float32 and plain.pose.dtype == torch.float32


def test_precision_and_device_choices():
    cpu = torch.device("cpu")
    assert resolve_precision("auto", cpu) is None, "fp32 on CPU by default"
    assert resolve_precision("bf16", cpu) == torch.bfloat16
    assert resolve_precision("fp32", torch.device("cuda", 0)) is None
    assert resolve_precision("auto", torch.device("cuda", 0)) == torch.bfloat16
    assert resolve_device("cpu") == cpu
    if not torch.cuda.is_available():
        assert resolve_device("auto") == cpu
        with pytest.raises(UserError, match="train.device"):
            resolve_device("cuda")
    with pytest.raises(UserError, match="train.device"):
        resolve_device("tpu:7")
