"""The full G3 model memorises a handful of samples (slow: 1–2 minutes on a shared CPU)."""

from __future__ import annotations

import pytest
import torch

from paidvit.geometry import geodesic_angle
from paidvit.losses import PaidVitObjective
from paidvit.models import build_model

from .synthetic import NUM_ILLUM, make_batch, tiny_config

STEPS = 200
SAMPLES = 6


def pose_errors(model, view) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample ``E_R`` (degrees) and relative ``e_t`` of the model (eval mode) on a view."""
    model.eval()
    with torch.no_grad():
        R, t = model.recover(model(view.image).pose, view.K, view.dist, view.crop)
    model.train()
    e_t = (t - view.t_cam_obj).norm(dim=-1) / view.t_cam_obj.norm(dim=-1)
    return geodesic_angle(R, view.R_cam_obj).rad2deg(), e_t


def overfit(steps: int = STEPS) -> tuple[list[float], torch.Tensor, torch.Tensor]:
    """Train the full G3 model (ViT-Ti/16 at 32×32) on one fixed batch of plain, strong and
    rotated views; returns the total loss per step and the final per-sample E_R, e_t."""
    torch.manual_seed(0)
    cfg = tiny_config("configs/g3.yaml", "model.pose_head.hidden_dim=128")
    model = build_model(cfg.model, NUM_ILLUM).train()
    objective = PaidVitObjective(cfg.loss, cfg.model)
    batch = make_batch(SAMPLES, model.img_size, model.mask_size[0], seed=1)
    optimizer = torch.optim.AdamW(model.parameters(), lr=2e-4, weight_decay=0.0)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, steps)
    totals = []
    for _ in range(steps):
        loss = objective(model, batch)
        optimizer.zero_grad()
        loss.total.backward()
        optimizer.step()
        schedule.step()
        totals.append(loss.total.item())
    return totals, *pose_errors(model, batch.plain)


@pytest.mark.slow
def test_g3_overfits_a_handful_of_samples():
    totals, E_R_deg, e_t = overfit()
    assert sum(totals[-10:]) / 10 < sum(totals[:10]) / 10 - 3.0
    assert E_R_deg.max() < 5.0, E_R_deg
    assert e_t.max() < 0.02, e_t
