"""The evaluation runner: label poses verbatim, and a pluggable box source."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from paidvit.data import open_speedplus
from paidvit.eval.predictions import read_predictions_csv, write_predictions_csv
from paidvit.eval.runner import EvalSettings, keypoint_boxes, predict_domain
from paidvit.eval.tables import domain_table
from paidvit.train import load_model_from_checkpoint

SETTINGS = EvalSettings(device=torch.device("cpu"), batch_size=4, progress=False)


class ShiftedKeypointBoxes:
    """A stand-in localiser: the label keypoint box moved right by ``shift`` of its width."""

    def __init__(self, root, shift: float) -> None:
        self.root, self.shift, self.name = root, shift, f"keypoints+{shift}"

    def boxes(self, records, images):
        assert len(images) == len(records) and images[0].ndim == 2
        box = keypoint_boxes(records, self.root)
        dx = self.shift * (box[:, 2] - box[:, 0])
        return box + torch.stack((dx, torch.zeros_like(dx), dx, torch.zeros_like(dx)), dim=-1)


@pytest.fixture(scope="module")
def loaded(tiny_checkpoint, speedplus_mini):
    model, cfg, _ = load_model_from_checkpoint(tiny_checkpoint)
    return model, cfg, open_speedplus(speedplus_mini)


def test_label_poses_are_the_label_file_values(loaded):
    model, cfg, root = loaded
    pred = predict_domain(model, cfg, root, "sunlamp", SETTINGS)
    records = root.split("sunlamp")
    assert pred.filenames == [r.filename for r in records]
    np.testing.assert_array_equal(pred.q_gt, [r.q_wxyz for r in records])
    np.testing.assert_array_equal(pred.t_gt, [r.t_cam_obj_m for r in records])
    assert pred.box_iou is None


def test_box_source_sets_the_crop_and_records_the_iou(loaded, tmp_path):
    model, cfg, root = loaded
    exact = predict_domain(model, cfg, root, "lightbox", SETTINGS, ShiftedKeypointBoxes(root, 0.0))
    np.testing.assert_allclose(exact.box_iou, 1.0, atol=1e-9)
    shifted = predict_domain(
        model, cfg, root, "lightbox", SETTINGS, ShiftedKeypointBoxes(root, 0.5)
    )
    # a box moved by half its width overlaps the true one by 1/3 (clipping at the border aside)
    assert np.median(shifted.box_iou) == pytest.approx(1 / 3, abs=0.05)
    assert not np.allclose(shifted.t_pred, exact.t_pred)  # another crop, another prediction
    assert np.isfinite(shifted.residual).all() and shifted.logvar.shape == (6, 9)
    row = domain_table(shifted)
    assert row["box_iou"]["median"] == pytest.approx(np.median(shifted.box_iou))
    back = read_predictions_csv(write_predictions_csv(tmp_path / "p.csv", [shifted]))[0]
    np.testing.assert_array_equal(back.box_iou, shifted.box_iou)
