"""Report figures: overlays drawn where OpenCV projects, calibration binning, case choice."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paidvit.constants import (
    SPEEDPLUS_CAMERA_MATRIX,
    SPEEDPLUS_DIST_COEFFS,
    TANGO_KEYPOINTS_M,
    TANGO_WIREFRAME_EDGES,
)
from paidvit.eval.cases import select_cases
from paidvit.eval.figures import (
    PoseOverlay,
    TokenMaps,
    _binned_rms,
    overlay_figure,
    save_png,
    token_maps_figure,
)

from .labels import perturbed, random_labels

K = np.array(SPEEDPLUS_CAMERA_MATRIX)
DIST = np.array(SPEEDPLUS_DIST_COEFFS)


def _overlay() -> PoseOverlay:
    R_gt = Rotation.from_euler("xyz", [40, -20, 70], degrees=True).as_matrix()
    R_pred = Rotation.from_euler("xyz", [45, -15, 75], degrees=True).as_matrix()
    t_gt = np.array([0.4, -0.3, 7.0])
    image = np.zeros((1200, 1920), np.uint8)
    return PoseOverlay(image, K, DIST, R_gt, t_gt, R_pred, t_gt + [0.1, 0, 0.4], "t", 5.0, 0.4)


def _opencv(R: np.ndarray, t: np.ndarray, points: np.ndarray) -> np.ndarray:
    uv, _ = cv2.projectPoints(points, cv2.Rodrigues(R)[0], t, K, DIST)
    return uv.reshape(-1, 2)


def test_overlay_draws_truth_solid_and_prediction_dashed_where_opencv_projects():
    case = _overlay()
    fig = overlay_figure(case)
    lines = fig.axes[0].lines
    n_edges = len(TANGO_WIREFRAME_EDGES)
    per_pose = n_edges + 1 + 3  # edges, antenna-tip markers, three axes
    assert len(lines) == 2 * per_pose
    keypoints = np.asarray(TANGO_KEYPOINTS_M)
    for offset, R, t, style in ((0, case.R_gt, case.t_gt, "-"), (per_pose, case.R_pred,
                                case.t_pred, "--")):  # fmt: skip
        uv = _opencv(R, t, keypoints)
        for k, (i, j) in enumerate(TANGO_WIREFRAME_EDGES):
            line = lines[offset + k]
            assert line.get_linestyle() == style
            np.testing.assert_allclose(np.c_[line.get_xdata(), line.get_ydata()], uv[[i, j]],
                                       atol=1e-6)  # fmt: skip
        axes = lines[offset + n_edges + 1 : offset + per_pose]
        tips = _opencv(R, t, np.vstack([np.zeros(3), 0.5 * np.eye(3)]))
        for a, line in enumerate(axes):
            assert line.get_linestyle() == style
            np.testing.assert_allclose(line.get_xydata()[1], tips[a + 1], atol=1e-6)
    x0, x1 = fig.axes[0].get_xlim()
    uv = _opencv(case.R_gt, case.t_gt, keypoints)
    assert x0 < uv[:, 0].min() and uv[:, 0].max() < x1  # zoomed on the target


def test_binned_rms_recovers_the_sigma_of_calibrated_errors():
    rng = np.random.default_rng(0)
    sigma = np.exp(rng.uniform(np.log(0.01), np.log(1.0), 20_000))
    residual = rng.normal(0.0, sigma)
    mean_sigma, rms = _binned_rms(sigma, residual, bins=8)
    assert len(mean_sigma) == 8 and np.all(np.diff(mean_sigma) > 0)
    np.testing.assert_allclose(rms / mean_sigma, 1.0, atol=0.12)
    _, rms_over = _binned_rms(sigma, 3 * residual, bins=8)
    np.testing.assert_allclose(rms_over / mean_sigma, 3.0, rtol=0.12)


def test_select_cases_ranks_by_the_domain_score():
    pred = perturbed("lightbox", *random_labels(9, seed=4), seed=5)
    score = pred.scores().score
    chosen = select_cases(pred)
    assert score[chosen["best"]] == score.min() and score[chosen["worst"]] == score.max()
    assert score[chosen["median"]] == np.sort(score)[4]


@pytest.mark.parametrize("parts", ["all", "g0"])
def test_token_maps_figure_has_one_panel_per_available_map(tmp_path, parts):
    rng = np.random.default_rng(0)
    full = parts == "all"
    maps = TokenMaps(
        crop=rng.random((32, 32)),
        alpha=rng.random((2, 2)) if full else None,
        patch_logvar=rng.random((2, 2)) if full else None,
        gradcam=rng.random((32, 32)),
        mask_pred=rng.random((8, 8)) if full else None,
        mask_true=(rng.random((8, 8)) > 0.5) if full else None,
    )
    fig = token_maps_figure(maps, "title")
    image_axes = [ax for ax in fig.axes if ax.get_title()]
    assert len(image_axes) == (5 if full else 2)
    path = save_png(fig, tmp_path / "maps.png")
    assert path.read_bytes()[:4] == b"\x89PNG"
