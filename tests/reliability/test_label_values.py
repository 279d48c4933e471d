"""Impossible reference labels are refused by every command that reads them, in one line
naming the entry, before any work — as training refuses them (found by the sweep:
``evaluate`` ran the whole inference, then blamed "the model's prediction"; ``score``
read the labels unchecked)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest

from tests.checkpoints import write_random_checkpoint
from tests.eval.labels import write_label_root

from .conftest import one_line_error

BAD_LABELS = [
    ({"q_vbs2tango_true": [math.nan, 0.0, 0.0, 1.0]}, "non-finite quaternion"),
    ({"q_vbs2tango_true": [0.0, 0.0, 0.0, 0.0]}, "non-unit quaternion"),
    ({"r_Vo2To_vbs_true": [0.0, 0.0, -5.0]}, "behind the camera"),
]


def _break_first_entry(label_file: Path, change: dict) -> None:
    entries = json.loads(label_file.read_text())
    entries[0].update(change)
    label_file.write_text(json.dumps(entries, allow_nan=True))


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ckpt") / "last.pt"
    return write_random_checkpoint(path, "configs/tiny.yaml", ["model.backbone.img_size=32"])


@pytest.mark.parametrize("change, message", BAD_LABELS)
def test_evaluate_refuses_an_impossible_test_label_before_inference(
    speedplus_mini, checkpoint, tmp_path, capsys, change, message
):
    root = shutil.copytree(speedplus_mini, tmp_path / "root")
    _break_first_entry(root / "lightbox" / "test.json", change)
    line = one_line_error(capsys, ["evaluate", "--checkpoint", str(checkpoint), "--data",
                                   str(root), "--out", str(tmp_path / "ev"), "--domains",
                                   "lightbox", "--boxes", "truth", "--no-progress",
                                   "--no-report"], "test.json", "entry 0", message)  # fmt: skip
    assert "--skip-bad" not in line  # evaluate has no such option


@pytest.mark.parametrize("change, message", BAD_LABELS)
def test_score_refuses_an_impossible_label(tmp_path, capsys, change, message):
    root = write_label_root(tmp_path / "labels")
    _break_first_entry(root / "lightbox" / "test.json", change)
    rows = []
    for domain in ("lightbox", "sunlamp"):
        for entry in json.loads((root / domain / "test.json").read_text()):
            rows.append(f"{domain},{entry['filename']},1,0,0,0,0,0,5")
    sub = tmp_path / "sub.csv"
    sub.write_text("\n".join(rows) + "\n")
    one_line_error(capsys, ["score", "--submission", str(sub), "--data", str(root)],
                   "lightbox/test.json", "entry 0", message)  # fmt: skip


def test_a_checkpoint_without_its_config_is_one_line(checkpoint, tmp_path, capsys):
    import torch

    ckpt = torch.load(checkpoint, weights_only=False)
    del ckpt["config"]
    path = tmp_path / "no-config.pt"
    torch.save(ckpt, path)
    one_line_error(capsys, ["export", "--checkpoint", str(path), "--out", str(tmp_path / "m.onnx")],
                   "no-config.pt", "not a paidvit training checkpoint (no config)")  # fmt: skip


def test_every_domain_s_labels_are_checked_once_before_any_inference(
    speedplus_mini, checkpoint, tmp_path, capsys, monkeypatch
):
    """A bad label in the second domain is found before the first domain is predicted."""
    import paidvit.eval.evaluation as evaluation

    root = shutil.copytree(speedplus_mini, tmp_path / "root")
    _break_first_entry(root / "sunlamp" / "test.json", BAD_LABELS[2][0])

    def no_inference(*args, **kwargs):
        raise AssertionError("inference ran before the labels were checked")

    monkeypatch.setattr(evaluation, "predict_domain", no_inference)
    one_line_error(capsys, ["evaluate", "--checkpoint", str(checkpoint), "--data", str(root),
                            "--out", str(tmp_path / "ev"), "--domains", "lightbox", "sunlamp",
                            "--no-progress", "--no-report"],
                   "sunlamp/test.json", "entry 0", "behind the camera")  # fmt: skip
