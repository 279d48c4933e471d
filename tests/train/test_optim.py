"""The optimisation protocol: √-scaled LR, weight-decay groups, warm-up + cosine, EMA."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from paidvit.config import BackboneConfig, TrainConfig
from paidvit.models.backbone import VitBackbone
from paidvit.train.optim import build_ema, build_optimizer, build_scheduler, scaled_lr


def test_lr_scales_with_the_square_root_of_the_global_batch():
    assert scaled_lr(1e-4, 32) == pytest.approx(1e-4)
    assert scaled_lr(1e-4, 8 * 24) == pytest.approx(1e-4 * math.sqrt(6))
    assert scaled_lr(2e-4, 8) == pytest.approx(1e-4)
    with pytest.raises(ValueError):
        scaled_lr(1e-4, 0)


class _Wrapped(nn.Module):
    """A ViT nested like PAID-ViT's (``backbone.vit.*``) plus a head and a mask token."""

    def __init__(self) -> None:
        super().__init__()
        self.backbone = VitBackbone(BackboneConfig(name="vit_tiny_patch16_224", img_size=32))
        self.head = nn.Sequential(nn.LayerNorm(192), nn.Linear(192, 9))
        self.mask_token = nn.Parameter(torch.zeros(1, 1, 192))


def test_no_weight_decay_on_norms_biases_position_embeddings_and_tokens():
    model = _Wrapped()
    opt = build_optimizer(model, TrainConfig(weight_decay=0.05), lr=1e-3)
    decay_of = {id(p): g["weight_decay"] for g in opt.param_groups for p in g["params"]}
    names = dict(model.named_parameters())
    assert set(decay_of) == {id(p) for p in names.values()}, "every parameter is optimised"
    for name, p in names.items():
        no_decay = (
            p.ndim <= 1 or name.endswith((".pos_embed", "cls_token", "mask_token"))
        )  # fmt: skip
        assert decay_of[id(p)] == (0.0 if no_decay else 0.05), name
    assert decay_of[id(names["backbone.vit.pos_embed"])] == 0.0
    assert decay_of[id(names["backbone.vit.blocks.0.attn.qkv.weight"])] == 0.05


def _lrs(cfg: TrainConfig, total: int, per_epoch: int) -> list[float]:
    opt = torch.optim.AdamW([nn.Parameter(torch.zeros(1))], lr=1.0)
    sched = build_scheduler(opt, cfg, total_steps=total, steps_per_epoch=per_epoch)
    out = []
    for step in range(total):
        sched.step_update(step + 1)  # as the trainer does before update step + 1
        out.append(opt.param_groups[0]["lr"])
    return out


def test_warmup_then_cosine_to_the_floor():
    cfg = TrainConfig(warmup_epochs=2, min_lr_ratio=0.01)
    lrs = _lrs(cfg, total=100, per_epoch=10)  # 20 warm-up updates, 80 cosine
    assert lrs[0] == pytest.approx(1 / 20), "the first update is not wasted at LR 0"
    assert all(b > a for a, b in zip(lrs[:20], lrs[1:20], strict=False))
    assert lrs[19] == pytest.approx(1.0)
    cosine = lrs[20:]
    assert all(b <= a for a, b in zip(cosine, cosine[1:], strict=False))
    # update 20 + i + 1 is i + 1 updates into the 80-update cosine
    middle = 0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * 40 / 80))
    assert cosine[39] == pytest.approx(middle)
    assert lrs[-1] == pytest.approx(0.01), "the last update runs at min_lr_ratio × LR"


def test_the_schedule_resumes_from_its_state_dict():
    cfg = TrainConfig(warmup_epochs=1)
    opt = torch.optim.AdamW([nn.Parameter(torch.zeros(1))], lr=0.5)
    sched = build_scheduler(opt, cfg, total_steps=50, steps_per_epoch=10)
    sched.step_update(30)
    expected = opt.param_groups[0]["lr"]
    opt2 = torch.optim.AdamW([nn.Parameter(torch.zeros(1))], lr=123.0)
    opt2.load_state_dict(opt.state_dict())
    sched2 = build_scheduler(opt2, cfg, total_steps=50, steps_per_epoch=10)
    sched2.load_state_dict(sched.state_dict())
    sched2.step_update(30)
    assert opt2.param_groups[0]["lr"] == expected


def test_ema_follows_the_model_and_can_be_off():
    assert build_ema(nn.Linear(2, 2), TrainConfig(ema=False)) is None
    model = nn.Linear(2, 2)
    ema = build_ema(model, TrainConfig(ema_decay=0.5))
    start = model.weight.detach().clone()
    with torch.no_grad():
        model.weight.add_(1.0)
    ema.update(model, step=5)
    assert torch.allclose(ema.module.weight, start + 0.5)
