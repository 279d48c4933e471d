"""The timm backbone wrapper: token split, hybrid and register models, weights, errors.

No test touches the network: hub access is replaced by failures or a local cache.
"""

from __future__ import annotations

import time

import huggingface_hub
import pytest
import timm
import torch
from huggingface_hub import constants as hf_constants
from safetensors.torch import save_file

from paidvit.config import BackboneConfig, load_config
from paidvit.errors import UserError
from paidvit.models import VitBackbone, backbone_mean_std, describe_init, pretrained, weights_tag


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


def test_patch_size_and_depth_override_the_timm_model():
    backbone = VitBackbone(_cfg("vit_tiny_r_s16_p8_224", 64, patch_size=4, depth=3)).eval()
    assert backbone.grid_size == (4, 4) and backbone.patch_size == 16  # stem 4 × patch 4
    assert len(backbone.vit.blocks) == 3
    f_cls, F_patch = backbone(torch.randn(1, 3, 64, 64))
    assert F_patch.shape == (1, 16, backbone.embed_dim)
    assert VitBackbone(_cfg("vit_tiny_r_s16_p8_224", 64)).grid_size == (2, 2)  # the default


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
    with pytest.raises(UserError) as info:  # a ViT-S file for a ViT-Ti: one line, the cause
        VitBackbone(_cfg(weights=str(path)))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("model.backbone: cannot load vit_tiny_patch16_224 weights from")
    assert "size mismatch for" in message and "model.backbone.pretrained=false" in message


def _online(monkeypatch, connect) -> list:
    """Leave the suite's offline mode; ``connect`` replaces the socket connection; the
    returned list records every download attempt (there must be none)."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "0")
    monkeypatch.setattr(hf_constants, "HF_HUB_OFFLINE", False)
    monkeypatch.setattr(pretrained.socket, "create_connection", connect)
    downloads: list = []
    monkeypatch.setattr(huggingface_hub, "hf_hub_download", lambda *a, **k: downloads.append(a))
    return downloads


def _assert_offline_message(message: str) -> None:
    assert "\n" not in message
    assert message.startswith(
        "model.backbone: cannot download the pretrained weights of "
        "vit_tiny_patch16_224.augreg_in21k_ft_in1k from the timm hub"
    )
    assert "model.backbone.weights=PATH" in message
    assert "model.backbone.pretrained=false" in message


def test_offline_mode_is_one_line_at_once(empty_hub_cache):
    start = time.perf_counter()
    with pytest.raises(UserError) as info:  # HF_HUB_OFFLINE=1: the suite's conftest
        VitBackbone(_cfg(pretrained=True))
    assert time.perf_counter() - start < 5.0
    _assert_offline_message(str(info.value))
    assert "HF_HUB_OFFLINE" in str(info.value)


def test_unreachable_hub_fails_without_downloading(empty_hub_cache, monkeypatch):
    def no_network(address, timeout=None):
        raise OSError("[Errno -2] Name or service not known")

    downloads = _online(monkeypatch, no_network)
    with pytest.raises(UserError) as info:
        VitBackbone(_cfg(pretrained=True))
    _assert_offline_message(str(info.value))
    assert "huggingface.co unreachable" in str(info.value) and downloads == []


def test_a_silent_hub_is_given_up_after_the_probe_timeout(empty_hub_cache, monkeypatch):
    def hang(address, timeout=None):
        time.sleep(2.0)
        raise OSError("timed out")

    downloads = _online(monkeypatch, hang)
    monkeypatch.setattr(pretrained, "HUB_PROBE_TIMEOUT_S", 0.2)
    start = time.perf_counter()
    with pytest.raises(UserError, match="did not answer within 0.2 s") as info:
        VitBackbone(_cfg(pretrained=True))
    assert time.perf_counter() - start < 1.5 and downloads == []
    _assert_offline_message(str(info.value))


def test_hub_weights_in_the_local_cache_load_offline(empty_hub_cache):
    source = timm.create_model("vit_tiny_patch16_224", img_size=64, num_classes=0)
    repo = empty_hub_cache / "models--timm--vit_tiny_patch16_224.augreg_in21k_ft_in1k"
    snapshot = repo / "snapshots" / "0123abcd"
    snapshot.mkdir(parents=True)
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text("0123abcd")
    save_file({k: v.contiguous() for k, v in source.state_dict().items()},
              snapshot / "model.safetensors")  # fmt: skip
    backbone = VitBackbone(_cfg(img_size=32, pretrained=True))  # offline (HF_HUB_OFFLINE=1)
    torch.testing.assert_close(
        backbone.vit.blocks[0].mlp.fc1.weight, source.blocks[0].mlp.fc1.weight
    )
    assert backbone.vit.pos_embed.shape == (1, 1 + 4, 192)


def test_the_paper_configs_pin_imagenet_weights_and_their_normalisation():
    cfg = load_config("configs/g3.yaml").model.backbone
    assert cfg.pretrained and cfg.weights is None
    assert cfg.name == "vit_base_patch16_224.augreg2_in21k_ft_in1k"
    assert weights_tag(cfg.name) == cfg.name  # the tag itself, not timm's current default
    tag_cfg = timm.get_pretrained_cfg(cfg.name)
    assert backbone_mean_std(cfg) == (tuple(tag_cfg.mean), tuple(tag_cfg.std))
    assert "pretrained ImageNet weights" in describe_init(cfg)
    for name in ("tiny", "demo_cpu", "demo_gpu", "lab_cpu", "lab_gpu"):
        other = load_config(f"configs/{name}.yaml").model.backbone
        assert not other.pretrained and other.weights is None, name
        assert "random init" in describe_init(other)
