"""``paidvit train``: one-line user errors, the run folder, loading the checkpoint back."""

from __future__ import annotations

import json
import shutil

import pytest
import torch

from paidvit.cli import main
from paidvit.config import load_config
from paidvit.train.checkpoint import load_checkpoint, load_model_from_checkpoint

from .conftest import REFERENCE_STEPS, TINY_CONFIG, set_args, train_args


def _one_line_error(capsys, args: list[str], *needles: str) -> str:
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("paidvit train: error: "), err
    assert all(n in err[-1] for n in needles), err[-1]
    assert not any("Traceback" in line for line in err)
    return err[-1]


def test_config_and_data_mistakes_are_one_line_errors(capsys, tmp_path, speedplus_mini):
    out = str(tmp_path / "run")
    base = ["train", "--config", str(TINY_CONFIG), "--out", out]
    _one_line_error(capsys, [*base, "--data", str(tmp_path / "nope")], "nope", "not found")
    _one_line_error(capsys, [*base, *set_args(["train.epochz=1"])], "train.epochz")
    _one_line_error(capsys, [*base, "--set", "train.precision=fp16"], "train.precision")
    _one_line_error(capsys, ["train", "--config", str(TINY_CONFIG)], "--out")
    _one_line_error(capsys, [*base], "--data")
    _one_line_error(capsys, ["train", "--resume", str(tmp_path)], "config.yaml")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "other.txt").write_text("x")
    _one_line_error(
        capsys, [*base, "--data", str(speedplus_mini)], "not empty", "choose another folder"
    )
    (tmp_path / "run" / "checkpoints").mkdir()
    (tmp_path / "run" / "checkpoints" / "last.pt").write_bytes(b"")
    _one_line_error(capsys, [*base, "--data", str(speedplus_mini)], "--resume")


def test_a_paper_config_offline_is_one_line_naming_both_ways_out(
    capsys, tmp_path, speedplus_mini, empty_hub_cache
):
    configs = TINY_CONFIG.parent
    args = ["train", "--config", str(configs / "g3.yaml"), "--data", str(speedplus_mini),
            "--out", str(tmp_path / "run")]  # fmt: skip
    needles = ("pretrained weights of vit_base_patch16_224.augreg2",
               "model.backbone.weights=PATH", "model.backbone.pretrained=false")  # fmt: skip
    line = _one_line_error(capsys, args, *needles)
    assert "HF_HUB_OFFLINE" in line and not (tmp_path / "run").exists()


def test_a_resumed_run_does_not_read_its_starting_weights_again(tmp_path, speedplus_mini):
    import timm
    from safetensors.torch import save_file

    weights = tmp_path / "vit_tiny.safetensors"
    source = timm.create_model("vit_tiny_patch16_224", img_size=32, num_classes=0)
    save_file({k: v.contiguous() for k, v in source.state_dict().items()}, weights)
    run = tmp_path / "run"
    first = set_args(["train.max_steps=1", f"model.backbone.weights={weights}"])
    assert main(train_args(speedplus_mini, run, *first)) == 0
    weights.unlink()  # gone: a resume takes every weight from the checkpoint
    assert main(["train", "--resume", str(run), *set_args(["train.max_steps=2"])]) == 0
    assert load_checkpoint(run / "checkpoints" / "last.pt")["progress"]["step"] == 2


def test_a_mask_term_without_masks_is_refused_and_partial_masks_are_counted(
    capsys, caplog, tmp_path, speedplus_mini
):
    root = tmp_path / "root"
    shutil.copytree(speedplus_mini, root)
    masks = root / "synthetic" / "masks"
    shutil.rmtree(masks)  # the SPEED+ download has none
    args = train_args(root, tmp_path / "run", "--set", "train.max_steps=1")
    needles = (f"{masks}: no masks for the 12 images of synthetic/train",
               "docs/conventions.md §3", "--set loss.mask=0")  # fmt: skip
    line = _one_line_error(capsys, args, *needles)
    assert "loss.mask = 1" in line and not (tmp_path / "run" / "checkpoints").exists()
    assert main([*args, "--set", "loss.mask=0"]) == 0  # without the mask term it trains
    capsys.readouterr()
    masks.mkdir()
    for image in sorted((root / "synthetic" / "images").iterdir())[:4]:  # 4 training images
        shutil.copy(speedplus_mini / "synthetic" / "masks" / f"{image.stem}.png", masks)
    assert main(train_args(root, tmp_path / "partial", "--set", "train.max_steps=1")) == 0
    assert "synthetic/train: masks for 4 of 12 images (33.3 %" in caplog.text


@pytest.fixture(scope="module")
def broken_root(speedplus_mini, tmp_path_factory):
    """speedplus_mini with one training image missing and one label entry malformed."""
    root = tmp_path_factory.mktemp("broken") / "root"
    shutil.copytree(speedplus_mini, root)
    labels = json.loads((root / "synthetic" / "train.json").read_text())
    (root / "synthetic" / "images" / labels[3]["filename"]).unlink()
    labels[5]["q_vbs2tango_true"] = [1.0, 0.0]
    (root / "synthetic" / "train.json").write_text(json.dumps(labels))
    return root


def test_a_broken_dataset_is_refused_unless_skip_bad(capsys, tmp_path, broken_root):
    args = train_args(broken_root, tmp_path / "run", "--set", "train.max_steps=1")
    _one_line_error(capsys, args, "train.json", "--skip-bad")
    assert not (tmp_path / "run" / "checkpoints" / "last.pt").exists()
    assert main([*args, "--skip-bad"]) == 0
    skipped = json.loads((tmp_path / "run" / "skipped_samples.json").read_text())
    entries = sorted(p["entry"] for p in skipped["skipped"])
    assert entries == [3, 5]
    ckpt = load_checkpoint(tmp_path / "run")
    assert ckpt["config"]["data"]["skip_bad"] is True


def test_a_run_writes_the_documented_run_folder(reference_run):
    run = reference_run
    names = {p.name for p in run.iterdir()}
    assert {"config.yaml", "run.json", "metrics.jsonl", "tb", "checkpoints"} <= names
    assert {p.name for p in (run / "checkpoints").iterdir()} == {"last.pt", "best.pt"}
    info = json.loads((run / "run.json").read_text())
    assert info["world_size"] == 1 and info["paidvit_version"] and info["command"]
    assert load_config(run / "config.yaml").model.backbone.img_size == 32
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    train_steps = [r["step"] for r in records if r["event"] == "train"]
    assert train_steps == list(range(1, REFERENCE_STEPS + 1))
    assert all({"loss", "lr", "images_per_s", "loss_rot", "loss_ppc"} <= set(r)
               for r in records if r["event"] == "train")  # fmt: skip
    vals = [r for r in records if r["event"] == "val"]
    assert [(r["step"], r["split"], r["count"]) for r in vals] == [
        (6, "synthetic/validation", 6), (12, "synthetic/validation", 6)
    ]  # fmt: skip
    best_val = min(vals, key=lambda r: r["score_mean"])
    assert records[-1]["event"] == "end" and records[-1]["best_step"] == best_val["step"]
    best = load_checkpoint(run / "checkpoints" / "best.pt")
    assert best["progress"]["step"] == best_val["step"]
    assert best["progress"]["best_score"] == best_val["score_mean"]


def test_load_model_from_checkpoint_gives_the_ema_or_raw_weights(reference_run):
    model, cfg, extra = load_model_from_checkpoint(reference_run / "checkpoints" / "last.pt")
    assert extra["weights"] == "ema" and extra["progress"]["step"] == REFERENCE_STEPS
    assert cfg.model.backbone.img_size == 32 and not model.training
    ckpt = torch.load(reference_run / "checkpoints" / "last.pt", weights_only=True)
    for name, tensor in model.state_dict().items():
        assert torch.equal(tensor, ckpt["ema"][name])
    raw, _, extra = load_model_from_checkpoint(reference_run, use_ema=False)
    assert extra["weights"] == "model"
    assert any(not torch.equal(a, b) for a, b in zip(
        raw.state_dict().values(), model.state_dict().values(), strict=True))  # fmt: skip
    with torch.no_grad():
        out = model(torch.zeros(2, 3, 32, 32))
    assert out.pose.shape == (2, 9) and torch.isfinite(out.pose).all()


def test_val_every_steps_validates_between_epoch_ends_once_per_step(tmp_path, speedplus_mini):
    from paidvit.cli import main

    run = tmp_path / "run"
    args = train_args(speedplus_mini, run, "--set", "train.val_every_steps=4")
    assert main(args) == 0  # 2 epochs of 6 steps: validations at 4, 6, 8, 12 (not 12 twice)
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in records if r["event"] == "val"] == [4, 6, 8, 12]


def test_training_says_when_the_region_decoder_is_missing(monkeypatch, caplog, tmp_path,
                                                          speedplus_mini):  # fmt: skip
    from paidvit.train import data_setup

    monkeypatch.setattr(data_setup, "REGION_DECODING", False)
    assert main(train_args(speedplus_mini, tmp_path / "run", "--set", "train.max_steps=1")) == 0
    assert "paidvit.data._jpeg_region is not built" in caplog.text
    caplog.clear()
    off = ["--set", "train.max_steps=1", "--set", "data.region_decode=false"]
    assert main(train_args(speedplus_mini, tmp_path / "off", *off)) == 0
    assert "_jpeg_region" not in caplog.text  # asked for whole decodes: nothing to say
