"""The PAID-ViT model: every config trains, variants are switches, inference is minimal."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from paidvit.errors import UserError
from paidvit.geometry import geodesic_angle
from paidvit.losses import PaidVitObjective
from paidvit.models import PaidViT, PaidVitOutput, build_model

from .synthetic import NUM_ILLUM, make_batch, tiny_config

CONFIGS = sorted(Path(__file__).resolve().parents[2].joinpath("configs").glob("*.yaml"))


def _tiny_model(path="configs/g3.yaml", *extra) -> tuple[PaidViT, object]:
    cfg = tiny_config(path, *extra)
    torch.manual_seed(0)
    return build_model(cfg.model, NUM_ILLUM), cfg


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_every_config_trains_every_parameter(path):
    model, cfg = _tiny_model(str(path))
    model.train()
    batch = make_batch(3, model.img_size, model.mask_size[0])
    loss = PaidVitObjective(cfg.loss, cfg.model)(model, batch)
    assert torch.isfinite(loss.total)
    loss.total.backward()
    missing = [n for n, p in model.named_parameters() if p.requires_grad and p.grad is None]
    nonfinite = [
        n for n, p in model.named_parameters() if p.grad is not None and not p.grad.isfinite().all()
    ]
    assert not missing and not nonfinite, (missing, nonfinite)
    expected = {"rot", "trans", "mid"} | {
        n for n in ("mask", "illum", "orth", "ppc", "se2") if getattr(cfg.loss, n) > 0
    }
    assert set(loss.terms) == expected


def test_disabled_parts_are_absent():
    g0, _ = _tiny_model("configs/g0.yaml")
    assert g0.streams is None and g0.paup is None and g0.mask_head is None and g0.illum_head is None
    assert not g0.pose_head.nll
    g1, _ = _tiny_model("configs/g1.yaml")
    assert g1.mask_head is not None and g1.streams is None
    g3, _ = _tiny_model("configs/g3.yaml")
    assert all(m is not None for m in (g3.streams, g3.paup, g3.mask_head, g3.illum_head))
    assert g3.paup.spm.p == pytest.approx(0.15) and g3.pose_head.nll


def test_output_is_one_type_with_the_documented_shapes():
    model, _ = _tiny_model()
    image = torch.randn(2, 3, model.img_size, model.img_size)
    C, N = model.backbone.embed_dim, model.grid_size[0] * model.grid_size[1]
    train_out = model.train()(image)
    eval_out = model.eval()(image)
    assert type(train_out) is type(eval_out) is PaidVitOutput
    assert train_out.pose.shape == eval_out.pose.shape == (2, 9)
    assert train_out.pose_logvar.shape == (2, 9) and train_out.z_pose.shape == (2, 2 * C)
    assert train_out.alpha.shape == train_out.patch_logvar.shape == (2, N)
    assert train_out.mask_logits.shape == (2, 1, *model.mask_size)
    assert train_out.illum.shape == (2, NUM_ILLUM)
    assert train_out.tokens_s.shape == train_out.tokens_l.shape == (2, 1 + N, C)
    assert eval_out.mask_logits is None and eval_out.illum is None and eval_out.tokens_l is None
    assert model(image, with_mask=True).mask_logits.shape == (2, 1, *model.mask_size)
    assert model.mask_size == (4 * model.grid_size[0], 4 * model.grid_size[1])


def _count_calls(modules) -> list[int]:
    calls = [0]
    for m in modules:
        m.register_forward_hook(lambda *_: calls.__setitem__(0, calls[0] + 1))
    return calls


def test_inference_computes_only_the_pose_path_and_ignores_training_heads():
    model, _ = _tiny_model()
    model.eval()
    calls = _count_calls([model.mask_head, model.illum_head, model.streams.mlp_l])
    image = torch.randn(2, 3, model.img_size, model.img_size)
    pose = model(image).pose
    assert calls[0] == 0
    with torch.no_grad():
        for head in (model.mask_head, model.illum_head, model.streams.mlp_l):
            for p in head.parameters():
                p.normal_()
    torch.testing.assert_close(model(image).pose, pose)  # deterministic: SPM and drop off
    torch.testing.assert_close(model(image, with_mask=True, with_aux=True).pose, pose)


@pytest.mark.parametrize(
    ("source", "reads_s", "reads_l"),
    [("T0-s", True, False), ("T1-raw-z", False, False), ("T3-s+l", True, True)],
)
def test_token_sources(source, reads_s, reads_l):
    model, _ = _tiny_model("configs/g3.yaml", f"model.token_source={source}")
    model.eval()
    image = torch.randn(2, 3, model.img_size, model.img_size)
    pose = model(image).pose
    for stream, reads in ((model.streams.mlp_s, reads_s), (model.streams.mlp_l, reads_l)):
        saved = [p.detach().clone() for p in stream.parameters()]
        with torch.no_grad():
            for p in stream.parameters():
                p.normal_()
        changed = not torch.allclose(model(image).pose, pose)
        assert changed == reads, source
        with torch.no_grad():
            for p, s in zip(stream.parameters(), saved, strict=True):
                p.copy_(s)


def test_recover_inverts_the_targets():
    model, _ = _tiny_model()
    batch = make_batch(4, model.img_size, model.mask_size[0], rotated=False, weak=False)
    v = batch.plain
    R, t = model.recover(torch.cat((v.U, v.r6d), -1), v.K, v.dist, v.crop)
    assert geodesic_angle(R, v.R_cam_obj).max() < 1e-3
    torch.testing.assert_close(t, v.t_cam_obj, rtol=1e-4, atol=1e-4)


def test_hybrid_backbone_model_trains():
    model, cfg = _tiny_model(
        "configs/g3.yaml", "model.backbone.name=vit_tiny_r_s16_p8_224", "model.backbone.img_size=64"
    )
    assert model.grid_size == (2, 2) and model.patch_size == 32 and model.mask_size == (8, 8)
    model.train()
    loss = PaidVitObjective(cfg.loss, cfg.model)(model, make_batch(2, 64, 8))
    loss.total.backward()
    assert all(
        p.grad is not None and p.grad.isfinite().all()
        for p in model.parameters()
        if p.requires_grad
    )


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (
            ("model.idtd=false", "model.illum_head=false", "loss.illum=0", "loss.orth=0"),
            "model.token_source",
        ),
        (("model.paup=false",), "model.spm.p"),
        (
            ("model.idtd=false", "model.token_source=T1-raw-z", "loss.illum=0", "loss.orth=0"),
            "model.illum_head",
        ),
    ],
)
def test_contradictory_switches_name_the_key(overrides, key):
    cfg = tiny_config("configs/g3.yaml", *overrides)
    with pytest.raises(UserError, match=key.replace(".", r"\.")):
        build_model(cfg.model, NUM_ILLUM)


def test_gradient_checkpointing_gives_the_same_gradients():
    grads = []
    for checkpointing in (False, True):
        model, cfg = _tiny_model(
            "configs/g2.yaml", f"model.backbone.grad_checkpointing={checkpointing}"
        )
        assert model.backbone.vit.grad_checkpointing is checkpointing
        model.eval()  # no SPM: both runs see the same function
        image = torch.randn(
            2, 3, model.img_size, model.img_size, generator=torch.Generator().manual_seed(0)
        )
        model(image).pose.square().sum().backward()
        grads.append(model.backbone.vit.blocks[0].attn.qkv.weight.grad)
    torch.testing.assert_close(grads[0], grads[1])
