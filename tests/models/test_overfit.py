"""The full G3 model memorises a handful of samples (slow: a few minutes on a shared CPU).

Two checks: rendered samples of the ``speedplus_mini`` fixture through the real data
pipeline (training views: jittered crop, weak teacher view, rotated view), and a
batch of noise images with exact targets (the model and objective alone, no pipeline).
"""

from __future__ import annotations

import pytest
import torch

from paidvit.data import ILLUM_TARGET_NAMES, PoseDataset, collate_pose_batch, open_speedplus
from paidvit.data.batch import PoseBatch
from paidvit.geometry import geodesic_angle
from paidvit.losses import PaidVitObjective
from paidvit.models import PaidViT, backbone_mean_std, build_model

from .synthetic import make_batch, tiny_config

SAMPLES = 6
LR = 2e-4
"""Random-init ViTs stall above about 2e-4."""


def pose_errors(model: PaidViT, batch: PoseBatch) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample ``E_R`` (degrees) and relative ``e_t`` of the model (eval mode), plain view."""
    view = batch.plain
    model.eval()
    with torch.no_grad():
        R, t = model.recover(model(view.image).pose, view.K, view.dist, view.crop)
    model.train()
    e_t = (t - view.t_cam_obj).norm(dim=-1) / view.t_cam_obj.norm(dim=-1)
    return geodesic_angle(R, view.R_cam_obj).rad2deg(), e_t


def overfit(model: PaidViT, cfg, batch: PoseBatch, hold: int, decay: int) -> list[float]:
    """AdamW on one fixed batch: ``hold`` steps at :data:`LR`, then a cosine to 0 over
    ``decay`` steps. Returns the total loss per step."""
    objective = PaidVitObjective(cfg.loss, cfg.model)
    optimizer = torch.optim.AdamW(model.parameters(), lr=LR, weight_decay=0.0)
    cosine = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, decay)
    model.train()
    totals = []
    for step in range(hold + decay):
        loss = objective(model, batch)
        optimizer.zero_grad()
        loss.total.backward()
        optimizer.step()
        if step >= hold:
            cosine.step()
        totals.append(loss.total.item())
    return totals


def _assert_fitted(totals: list[float], E_R_deg: torch.Tensor, e_t: torch.Tensor) -> None:
    assert sum(totals[-10:]) / 10 < sum(totals[:10]) / 10 - 3.0
    assert E_R_deg.max() < 5.0, E_R_deg
    assert e_t.max() < 0.02, e_t


def mini_batch(root, cfg, model: PaidViT) -> PoseBatch:
    """The first :data:`SAMPLES` training samples of a SPEED+ root, as the trainer sees them."""
    dataset_root = open_speedplus(root)
    mean, std = backbone_mean_std(cfg.model.backbone)
    dataset = PoseDataset(
        dataset_root.split("synthetic/train")[:SAMPLES], dataset_root.camera,
        data_cfg=cfg.data, augment_cfg=cfg.augment, img_size=model.img_size,
        patch_size=model.patch_size, mean=mean, std=std, train=True, seed=0,
        rotation_target=cfg.model.rotation_target, depth_ref_m=cfg.model.depth_ref_m,
    )  # fmt: skip
    return collate_pose_batch([dataset[(0, i)] for i in range(SAMPLES)])


@pytest.mark.slow
def test_g3_overfits_rendered_samples_through_the_data_pipeline(speedplus_mini):
    cfg = tiny_config(
        "configs/g3.yaml", "model.backbone.img_size=64", "model.pose_head.hidden_dim=128"
    )
    torch.manual_seed(0)
    model = build_model(cfg.model, len(ILLUM_TARGET_NAMES))
    batch = mini_batch(speedplus_mini, cfg, model)
    assert batch.weak is not None and batch.rotated is not None
    totals = overfit(model, cfg, batch, hold=300, decay=200)
    _assert_fitted(totals, *pose_errors(model, batch))


@pytest.mark.slow
def test_g3_overfits_noise_images_with_exact_targets():
    cfg = tiny_config("configs/g3.yaml", "model.pose_head.hidden_dim=128")
    torch.manual_seed(0)
    model = build_model(cfg.model, 5)
    batch = make_batch(SAMPLES, model.img_size, model.mask_size[0], seed=1)
    totals = overfit(model, cfg, batch, hold=0, decay=200)
    _assert_fitted(totals, *pose_errors(model, batch))
