"""The timm backbone wrapper: token split, hybrid and register models, weights, errors."""

from __future__ import annotations

import pytest
import timm
import torch
from safetensors.torch import save_file

from paidvit.config import BackboneConfig
from paidvit.errors import UserError
from paidvit.models import VitBackbone, backbone_mean_std


def _cfg(name: str = "vit_tiny_patch16_224", img_size: int = 32, **kw) -> BackboneConfig:
    return BackboneConfig(name=name, img_size=img_size, drop_path_rate=0.0, **kw)


@pytest.mark.parametrize(
    ("name", "img_size", "grid", "stride", "prefix"),
    [
        ("vit_tiny_patch16_224", 32, (2, 2), 16, 1),
        ("vit_tiny_r_s16_p8_224", 64, (2, 2), 32, 1),  # hybrid: ResNet stem feeding ViT blocks
        ("vit_small_patch14_reg4_dinov2", 28, (2, 2), 14, 5),  # CLS + 4 register tokens
    ],
)
def test_tokens_split_cls_and_patches(name, img_size, grid, stride, prefix):
    backbone = VitBackbone(_cfg(name, img_size)).eval()
    assert (backbone.grid_size, backbone.patch_size, backbone.num_prefix_tokens) == (
        grid,
        stride,
        prefix,
    )
    image = torch.randn(2, 3, img_size, img_size)
    f_cls, F_patch = backbone(image)
    raw = backbone.raw_features(image)  # (B, P + N, C)
    C = backbone.embed_dim
    assert f_cls.shape == (2, C) and F_patch.shape == (2, grid[0] * grid[1], C)
    torch.testing.assert_close(f_cls, raw[:, 0])
    torch.testing.assert_close(F_patch, raw[:, prefix:])


def test_model_without_class_token_is_refused():
    # one prefix token, but it is a register token, not a CLS token
    with pytest.raises(UserError, match="no CLS token"):
        VitBackbone(_cfg("vit_wee_patch16_reg1_gap_256"))


def test_unknown_model_names_the_key():
    with pytest.raises(UserError, match="model.backbone.name"):
        VitBackbone(_cfg("vit_does_not_exist"))
    with pytest.raises(UserError, match="model.backbone.name"):
        backbone_mean_std(_cfg("vit_does_not_exist"))


def test_mean_std_from_timm_registry():
    assert backbone_mean_std(_cfg("vit_base_patch16_224")) == ((0.5,) * 3, (0.5,) * 3)
    mean, std = backbone_mean_std(_cfg("deit_tiny_patch16_224"))
    assert mean == pytest.approx((0.485, 0.456, 0.406)) and std == pytest.approx(
        (0.229, 0.224, 0.225)
    )


@pytest.mark.parametrize("suffix", [".safetensors", ".pth"])
def test_local_weights_are_loaded_and_pos_embed_resampled(tmp_path, suffix):
    source = timm.create_model("vit_tiny_patch16_224", img_size=64, num_classes=0)
    state = {k: v.contiguous() for k, v in source.state_dict().items()}
    path = tmp_path / f"weights{suffix}"
    save_file(state, path) if suffix == ".safetensors" else torch.save(state, path)
    backbone = VitBackbone(_cfg(img_size=32, weights=str(path)))
    torch.testing.assert_close(
        backbone.vit.blocks[0].attn.qkv.weight, source.blocks[0].attn.qkv.weight
    )
    assert backbone.vit.pos_embed.shape == (1, 1 + 4, 192)  # 4×4 grid resampled to 2×2


def test_missing_or_incompatible_weights_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="model.backbone.weights.*not found"):
        VitBackbone(_cfg(weights=str(tmp_path / "missing.pth")))
    path = tmp_path / "small.pth"
    torch.save(timm.create_model("vit_small_patch16_224", img_size=32).state_dict(), path)
    with pytest.raises(
        UserError, match="cannot load vit_tiny_patch16_224 weights from .*small.pth"
    ):
        VitBackbone(_cfg(weights=str(path)))


def test_unreachable_hub_is_a_user_error(monkeypatch):
    def offline(*args, **kwargs):
        raise OSError("We couldn't connect to 'https://huggingface.co'")

    monkeypatch.setattr(timm, "create_model", offline)
    with pytest.raises(UserError, match="timm hub.*model.backbone.weights"):
        VitBackbone(_cfg(pretrained=True))
