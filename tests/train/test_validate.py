"""Validation predictions: an exact predictor scores zero, shards assemble once per entry."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation
from torch import nn

from paidvit.constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS
from paidvit.data.batch import PoseBatch, PoseView
from paidvit.geometry import encode_pose
from paidvit.models import PaidVitOutput, output_to_pose
from paidvit.train.distributed import DistEnv
from paidvit.train.validate import gather_predictions, predict_split, score_summary


class _Oracle(nn.Module):
    """Reads the 9 crop targets the test wrote into the first pixels of each image."""

    def forward(self, image, with_mask=None, with_aux=None):
        pose = image[:, 0, 0, :9]
        return PaidVitOutput(pose=pose, z_pose=pose, pose_logvar=torch.zeros_like(pose))

    def recover(self, pose, K, dist, crop):
        return output_to_pose(pose, K, dist, crop, "apparent", 1.0)


def _batch(index: list[int], seed: int, noise: float = 0.0) -> PoseBatch:
    B = len(index)
    R = torch.from_numpy(Rotation.random(B, random_state=seed).as_matrix())
    rng = np.random.default_rng(seed)
    t = torch.from_numpy(np.column_stack([rng.uniform(-1, 1, (B, 2)), rng.uniform(4, 9, B)]))
    K = torch.tensor(SPEEDPLUS_CAMERA_MATRIX, dtype=torch.float64).expand(B, 3, 3)
    dist = torch.tensor(SPEEDPLUS_DIST_COEFFS, dtype=torch.float64).expand(B, 5)
    crop = torch.tensor([[900.0, 650.0, 500.0]], dtype=torch.float64).expand(B, 3)
    U, r6d = encode_pose(R, t, K, dist, crop)
    image = torch.zeros(B, 3, 16, 16)
    image[:, 0, 0, :9] = torch.cat((U, r6d), dim=-1).float() + noise
    view = PoseView(
        image=image, crop=crop.float(), K=K.float(), dist=dist.float(), R_cam_obj=R.float(),
        t_cam_obj=t.float(), U=U.float(), r6d=r6d.float(), mask=torch.zeros(B, 1, 4, 4),
        has_mask=torch.zeros(B, dtype=torch.bool), illum=torch.zeros(B, 11),
    )  # fmt: skip
    return PoseBatch(
        plain=view, index=torch.tensor(index), filenames=[f"img{i}.jpg" for i in index]
    )


def test_an_exact_predictor_scores_zero_and_keeps_entries_and_rng():
    batches = [_batch([0, 1, 2], seed=0), _batch([3, 4], seed=1)]
    entries = np.array([10, 11, 12, 13, 14])
    torch.manual_seed(0)
    expected_draw = torch.rand(1)
    torch.manual_seed(0)
    pred = predict_split(_Oracle(), batches, "synthetic/validation", entries, torch.device("cpu"))
    assert torch.equal(torch.rand(1), expected_draw), "validation leaves the global RNG alone"
    assert pred.entries.tolist() == [10, 11, 12, 13, 14]
    assert pred.filenames == [f"img{i}.jpg" for i in range(5)]
    summary = score_summary(pred)
    assert summary["count"] == 5 and summary["thresholds"] == 0.0
    assert summary["E_t_m_mean"] < 1e-5 and summary["E_R_deg_mean"] < 1e-3
    assert np.abs(pred.residual).max() < 1e-6


def test_an_offset_predictor_has_the_errors_of_its_offset_and_lightbox_uses_thresholds():
    pred = predict_split(_Oracle(), [_batch([0, 1], 0, noise=0.01)], "lightbox", [0, 1], "cpu")
    assert np.allclose(pred.residual, 0.01, atol=1e-6)
    summary = score_summary(pred)
    assert summary["thresholds"] == 1.0 and summary["score_mean"] > 0.01


def test_gathered_predictions_hold_each_entry_once_in_entry_order():
    padded = [_batch([2, 0], seed=3), _batch([1, 2], seed=4)]  # entry 2 twice (padding)
    pred = predict_split(_Oracle(), padded, "synthetic/validation", [0, 1, 2], "cpu")
    merged = gather_predictions(DistEnv(), pred)
    assert merged.entries.tolist() == [0, 1, 2]
    assert merged.filenames == ["img0.jpg", "img1.jpg", "img2.jpg"]
    assert np.array_equal(merged.t_gt[0], pred.t_gt[1])
