"""Checkpoints: atomic writes, weights_only loading, clear errors, RNG states."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch
from torch import nn

from paidvit.config import TrainConfig
from paidvit.errors import UserError
from paidvit.files import OutputError
from paidvit.train.checkpoint import (
    CHECKPOINT_VERSION,
    TrainProgress,
    atomic_save,
    load_checkpoint,
    make_checkpoint,
)
from paidvit.train.optim import build_optimizer, build_scheduler
from paidvit.train.runtime import capture_rng_state, restore_rng_state


def _toy_checkpoint(model: nn.Module, step: int = 3) -> dict:
    cfg = TrainConfig()
    opt = build_optimizer(model, cfg, lr=1e-3)
    model(torch.randn(4, 5)).sum().backward()
    opt.step()
    sched = build_scheduler(opt, cfg, total_steps=100, steps_per_epoch=10)
    return make_checkpoint(
        cfg_dict={"train": {"epochs": 1}}, num_illum_targets=11, model=model, ema=model,
        optimizer=opt, scheduler=sched, scaler=torch.amp.GradScaler("cpu", enabled=False),
        progress=TrainProgress(epoch=1, batch_in_epoch=2, step=step), rng=[capture_rng_state()],
    )  # fmt: skip


def test_checkpoint_round_trip_with_weights_only(tmp_path):
    model = nn.Sequential(nn.Linear(5, 7), nn.LayerNorm(7))
    path = tmp_path / "last.pt"
    atomic_save(_toy_checkpoint(model), path)
    ckpt = load_checkpoint(path)  # torch.load(weights_only=True) inside
    assert ckpt["version"] == CHECKPOINT_VERSION
    assert TrainProgress.from_dict(ckpt["progress"]) == TrainProgress(1, 2, 3)
    for name, tensor in model.state_dict().items():
        assert torch.equal(ckpt["model"][name], tensor)
    assert ckpt["optimizer"]["state"], "AdamW moments are stored"
    assert ckpt["scheduler"]["warmup_t"] == 30
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"]


def test_a_failed_write_leaves_the_previous_checkpoint_intact(tmp_path, monkeypatch):
    model = nn.Linear(5, 7)
    path = tmp_path / "last.pt"
    atomic_save(_toy_checkpoint(model, step=1), path)
    before = path.read_bytes()

    def disk_full(obj, f, *args, **kwargs):
        f.write(b"partial bytes")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", disk_full)
    with pytest.raises(OutputError, match=r"last\.pt: cannot write \(no space left on device\)"):
        atomic_save(_toy_checkpoint(model, step=2), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"], "temporary file removed"
    assert load_checkpoint(path)["progress"]["step"] == 1


def test_load_checkpoint_errors_name_the_file(tmp_path):
    with pytest.raises(UserError, match="checkpoint not found"):
        load_checkpoint(tmp_path / "missing.pt")
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {}}, foreign)
    with pytest.raises(UserError, match="foreign.pt: not a paidvit checkpoint"):
        load_checkpoint(foreign)
    pickled = tmp_path / "pickled.pt"
    torch.save({"obj": random.Random(0)}, pickled)  # refused by weights_only=True
    with pytest.raises(UserError, match="pickled.pt: not a readable paidvit checkpoint"):
        load_checkpoint(pickled)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"\x00not a zip file")
    with pytest.raises(UserError, match="garbage.pt: not a readable"):
        load_checkpoint(garbage)
    future = tmp_path / "future.pt"
    ckpt = _toy_checkpoint(nn.Linear(5, 7))
    torch.save({**ckpt, "version": CHECKPOINT_VERSION + 1, "paidvit_version": "9.0"}, future)
    with pytest.raises(UserError, match="format 2 written by paidvit 9.0"):
        load_checkpoint(future)


def _draws() -> tuple:
    return random.random(), np.random.rand(3).tolist(), torch.rand(3).tolist()  # noqa: NPY002


def test_rng_states_survive_a_weights_only_file(tmp_path):
    random.seed(1)
    np.random.seed(2)  # noqa: NPY002
    torch.manual_seed(3)
    _draws()
    np.random.randn()  # noqa: NPY002 (leaves a cached Gaussian in the legacy state)
    path = tmp_path / "rng.pt"
    torch.save(capture_rng_state(), path)
    expected = _draws()
    _draws()
    restore_rng_state(torch.load(path, weights_only=True))
    assert _draws() == expected


def test_a_checkpoint_of_a_pretrained_config_loads_offline(tmp_path, empty_hub_cache):
    from paidvit.train.checkpoint import load_model_from_checkpoint
    from tests.checkpoints import write_random_checkpoint

    tiny = ("model.backbone.name=vit_tiny_patch16_224", "model.backbone.img_size=32",
            "model.pose_head.hidden_dim=32")  # fmt: skip
    path = write_random_checkpoint(tmp_path / "last.pt", "g3.yaml", tiny)
    stored = load_checkpoint(path)["config"]["model"]["backbone"]
    assert stored["pretrained"] is True  # as a GPU run of the paper's config stores it
    model, cfg, _ = load_model_from_checkpoint(path)  # HF_HUB_OFFLINE=1, empty cache
    assert cfg.model.backbone.pretrained and model.img_size == 32
