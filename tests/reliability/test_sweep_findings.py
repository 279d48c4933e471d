"""What the reliability sweep (benchmarks/reliability_sweep.py) found, one test each."""

from __future__ import annotations

import numpy as np
import pytest

from paidvit.errors import UserError


@pytest.mark.parametrize("text", ["1_0,1,200,150", "١,1,200,150", "nan,1,2,3", "1,2,3"])
def test_a_bbox_takes_only_plain_finite_numbers(text):
    from paidvit.inference.cli import parse_bbox

    with pytest.raises(UserError, match="--bbox expects x1,y1,x2,y2"):
        parse_bbox(text)
    assert parse_bbox(" 10, 20.5,1e2,150 ") == (10.0, 20.5, 100.0, 150.0)


def test_an_onnx_export_must_be_named_onnx(tmp_path):
    from paidvit.export.onnx_export import check_export_target

    with pytest.raises(UserError, match=r"m.txt: an ONNX file must end in .onnx"):
        check_export_target(tmp_path / "m.txt", 17)
    assert check_export_target(tmp_path / "m.ONNX", 17) == tmp_path / "m.ONNX"


def test_a_budget_longer_than_a_week_is_a_typo():
    from paidvit.demo.budget import MAX_BUDGET_S, parse_duration_s

    with pytest.raises(UserError, match="at most 168h"):
        parse_duration_s("1000000h")
    assert parse_duration_s("168h") == MAX_BUDGET_S


@pytest.mark.parametrize("box", [(500.0, 500.0, 600.0, 600.0), (-50.0, 10.0, -1.0, 20.0),
                                 (10.0, 10.0, 10.0, 10.0)])  # fmt: skip
def test_random_erasing_survives_a_box_outside_the_crop(box):
    """adapt crops around the model's own boxes, which may lie outside the crop: the
    erasing rectangle's range was empty (numpy: high - low < 0) and adapt crashed."""
    from paidvit.data.photometric import _erase_place

    y0, y1, x0, x1, grey = _erase_place(np.random.default_rng(0), 0.2, box, (64, 64))
    assert y0 <= y1 and x0 <= x1 and 0.0 <= grey < 1.0


def test_adapt_refuses_a_checkpoint_without_its_config(speedplus_mini, tmp_path, capsys):
    import torch

    from tests.checkpoints import write_random_checkpoint

    from .conftest import one_line_error

    path = write_random_checkpoint(tmp_path / "c.pt", "configs/tiny.yaml")
    ckpt = torch.load(path, weights_only=False)
    del ckpt["config"]
    torch.save(ckpt, path)
    one_line_error(capsys, ["adapt", "--checkpoint", str(path), "--data", str(speedplus_mini),
                            "--domain", "lightbox", "--out", str(tmp_path / "a")],
                   "c.pt", "not a paidvit training checkpoint")  # fmt: skip


def test_a_metrics_file_with_a_nan_is_refused_naming_the_key(tmp_path):
    import json

    from paidvit.eval.tables import read_table

    table = {"sources": {"truth": "oracle"},
             "domains": {"lightbox": {"truth": {"E_R_deg": {"median": float("nan")}}}}}  # fmt: skip
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps(table))
    with pytest.raises(UserError, match=r"domains.lightbox.truth.E_R_deg.median is not a finite"):
        read_table(path)
    table["domains"]["lightbox"]["truth"]["E_R_deg"]["median"] = 12.5
    path.write_text(json.dumps(table))
    assert read_table(path)["domains"]["lightbox"]["truth"]["E_R_deg"]["median"] == 12.5
