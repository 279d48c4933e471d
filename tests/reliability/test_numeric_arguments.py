"""Numeric arguments outside their meaning are refused where they are used (one line).

``data cache --region nan`` wrote an all-zero cache, ``predict --mask-threshold -1`` took
the whole image as the box, ``export --opset 999`` ended in a traceback.
"""

from __future__ import annotations

import math

import pytest
import torch

from paidvit.cli import main
from paidvit.data.cache import REGION_RANGE, SIZE_RANGE, build_crop_cache
from paidvit.errors import UserError
from paidvit.export.onnx_export import MAX_OPSET, MIN_OPSET, check_export_target
from paidvit.inference.localization import THRESHOLD_RANGE, mask_to_box


@pytest.mark.parametrize("region", [math.nan, math.inf, -math.inf, 0.99, 0.0, -2.5, 20.5])
def test_a_cache_region_outside_its_range_is_refused_before_writing(speedplus_mini, tmp_path,
                                                                     region):  # fmt: skip
    with pytest.raises(UserError, match=r"--region must be a finite number in \[1, 20\]"):
        build_crop_cache(speedplus_mini, tmp_path / "cache", region=region)
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize("size", [15, 0, -1, 4097])
def test_a_cache_size_outside_its_range_is_refused(speedplus_mini, tmp_path, size):
    with pytest.raises(UserError, match=r"--size must be an integer in \[16, 4096\]"):
        build_crop_cache(speedplus_mini, tmp_path / "cache", size=size)


@pytest.mark.parametrize("threshold", [-1.0, 0.0, 1.0, 1.5, math.nan, math.inf])
def test_a_mask_threshold_outside_0_1_is_refused(threshold):
    logits = torch.zeros(1, 1, 8, 8)
    crop = torch.tensor([[50.0, 40.0, 60.0]])
    with pytest.raises(UserError, match=r"mask threshold must be a finite number in \(0, 1\)"):
        mask_to_box(logits, crop, (100, 80), 32, threshold=threshold)


def test_the_edges_of_the_ranges_are_inside():
    assert REGION_RANGE.contains(1.0) and REGION_RANGE.contains(20.0)
    assert SIZE_RANGE.contains(16) and SIZE_RANGE.contains(4096)
    assert THRESHOLD_RANGE.contains(1e-9) and THRESHOLD_RANGE.contains(1 - 1e-9)
    box, found = mask_to_box(torch.full((1, 1, 8, 8), 10.0), torch.tensor([[50.0, 40.0, 60.0]]),
                             (100, 80), 32, threshold=0.999)  # fmt: skip
    assert found.all() and torch.isfinite(box).all()


@pytest.mark.parametrize(
    "opset, exporter, ok",
    [(16, "torchscript", False), (17, "torchscript", True), (20, "torchscript", True),
     (21, "torchscript", False), (23, "dynamo", True), (24, "dynamo", False),
     (999, "torchscript", False), (-1, "dynamo", False)],
)  # fmt: skip
def test_opsets_are_bounded_per_exporter(tmp_path, opset, exporter, ok):
    if ok:
        check_export_target(tmp_path / "m.onnx", opset, exporter)
    else:
        with pytest.raises(UserError, match=rf"--opset must be in 17\.\.\d+ for the {exporter}"):
            check_export_target(tmp_path / "m.onnx", opset, exporter)


def test_the_opset_limits_are_torchs():
    from torch.onnx import _constants

    assert MIN_OPSET == 17
    assert MAX_OPSET["torchscript"] == _constants.ONNX_TORCHSCRIPT_EXPORTER_MAX_OPSET
    assert MAX_OPSET["dynamo"] == _constants.ONNX_MAX_OPSET


def test_export_opset_999_is_one_line(tmp_path, capsys):
    code = main(["export", "--checkpoint", str(tmp_path / "c.pt"), "--out",
                 str(tmp_path / "m.onnx"), "--opset", "999"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--opset must be in 17..20" in err[0]
