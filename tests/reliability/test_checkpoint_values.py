"""Checkpoints whose weights cannot give a right answer are refused with one line.

Non-finite weights, weights of another architecture or with missing keys, a resume whose
``--set`` changes the model, and non-finite predictions: each ends in one line naming
the file (or image) and exit status 2, never in a table of NaN or a traceback.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from paidvit.cli import main
from paidvit.errors import UserError
from paidvit.eval.predictions import check_poses
from paidvit.train.checkpoint import (
    FREE_ON_RESUME,
    load_checkpoint,
    load_model_from_checkpoint,
    model_config_changes,
)
from tests.eval.labels import TINY_OVERRIDES, perturbed, random_labels
from tests.eval.labels import write_random_checkpoint as tiny_checkpoint_of
from tests.train.conftest import train_args


@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory) -> Path:
    return tiny_checkpoint_of(tmp_path_factory.mktemp("good") / "last.pt", "g3.yaml", seed=0)


def _edited(good: Path, tmp_path: Path, edit) -> Path:
    ckpt = torch.load(good, weights_only=True)
    edit(ckpt)
    path = tmp_path / "edited.pt"
    torch.save(ckpt, path)
    return path


def _poison(state: dict, name: str, value: float) -> None:
    state[name] = state[name].clone()
    state[name].view(-1)[0] = value


EDITS = {
    "NaN in the EMA weights": (
        lambda c: _poison(c["ema"], "pose_head.out.weight", float("nan")),
        r"the ema weights hold non-finite values \(1 of \d+ tensors, first 'pose_head.out.weight'",
    ),
    "inf in the raw weights (EMA missing)": (
        lambda c: (c.update(ema=None), _poison(c["model"], "mask_head.out.bias", float("inf"))),
        r"the model weights hold non-finite values .*'mask_head.out.bias'",
    ),
    "a missing key": (
        lambda c: c["ema"].pop("pose_head.out.bias"),
        r"the ema weights do not fit the model .*1 missing \(first 'pose_head.out.bias'\)",
    ),
    "an unexpected key": (
        lambda c: c["ema"].update(extra=torch.zeros(3)),
        r"1 unexpected \(first 'extra'\)",
    ),
    "another architecture": (
        lambda c: c["config"]["model"]["pose_head"].update(hidden_dim=48),
        r"do not fit the model the config builds \(another architecture\?\): .*of another shape",
    ),
    "not tensors": (
        lambda c: c["ema"].update({"pose_head.out.bias": [1, 2]}),
        r"the ema weights are not a state dict of tensors",
    ),
    "a stored config out of range": (
        lambda c: c["config"]["model"].update(depth_ref_m=0.0),
        r"stored config: config key 'model.depth_ref_m' must be a finite number > 0",
    ),
}


@pytest.mark.parametrize("case", sorted(EDITS))
def test_an_unusable_checkpoint_is_one_line(good_checkpoint, tmp_path, case):
    edit, message = EDITS[case]
    path = _edited(good_checkpoint, tmp_path, edit)
    with pytest.raises(UserError, match=message) as info:
        load_model_from_checkpoint(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


@pytest.mark.parametrize("command", ["evaluate", "export", "predict"])
def test_commands_refuse_nan_weights(good_checkpoint, tmp_path, capsys, speedplus_mini, command):
    path = _edited(good_checkpoint, tmp_path, EDITS["NaN in the EMA weights"][0])
    argv = {
        "evaluate": ["evaluate", "--checkpoint", str(path), "--data", str(speedplus_mini),
                     "--out", str(tmp_path / "eval"), "--no-report", "--no-progress"],
        "export": ["export", "--checkpoint", str(path), "--out", str(tmp_path / "m.onnx")],
        "predict": ["predict", str(next((speedplus_mini / "lightbox" / "images").iterdir())),
                    "--checkpoint", str(path), "--out", str(tmp_path / "pred")],
    }[command]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hold non-finite values" in err[0], err
    assert not (tmp_path / "eval" / "metrics.json").exists()


def test_non_finite_predictions_are_refused_naming_the_image():
    pred = perturbed("lightbox", *random_labels(3, 0), seed=1)
    check_poses(pred)
    pred.t_pred[2, 1] = np.nan
    with pytest.raises(UserError, match=r"lightbox image 'img000003.jpg': column 'ty' is not"):
        check_poses(pred)
    pred = perturbed("lightbox", *random_labels(3, 0), seed=1)
    pred.q_pred[0] = 0.0
    with pytest.raises(UserError, match=r"image 'img000001.jpg': the quaternion is zero"):
        check_poses(pred)


# --- resuming with --set ------------------------------------------------------------------


def test_model_changes_are_named_and_free_keys_are_not(good_checkpoint):
    from paidvit.config import config_from_dict

    stored = load_checkpoint(good_checkpoint)["config"]
    cfg = config_from_dict(stored)
    assert model_config_changes(stored, cfg) == []
    cfg.model.backbone.drop_path_rate, cfg.model.spm.p = 0.3, 0.0  # regularisation: free
    assert {"model.backbone.drop_path_rate", "model.spm.p"} <= set(FREE_ON_RESUME)
    assert model_config_changes(stored, cfg) == []
    cfg.model.pose_head.hidden_dim, cfg.model.rotation_target = 64, "camera"
    assert model_config_changes(stored, cfg) == [
        f"model.pose_head.hidden_dim: {stored['model']['pose_head']['hidden_dim']} → 64",
        "model.rotation_target: 'apparent' → 'camera'",
    ]


def test_resume_refuses_a_set_that_changes_the_model(speedplus_mini, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(train_args(speedplus_mini, run, "--set", "train.max_steps=1")) == 0
    assert main(["train", "--resume", str(run), "--set", "model.depth_ref_m=2.0",
                 "--set", "model.mask_channels=32"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--resume cannot change the model" in err
    assert "model.mask_channels: " in err and "model.depth_ref_m: 1.0 → 2.0" in err


def test_tiny_overrides_are_the_evaluation_tests(good_checkpoint):
    cfg = load_model_from_checkpoint(good_checkpoint)[1]
    assert cfg.model.backbone.img_size == 32 and "model.backbone.img_size=32" in TINY_OVERRIDES
