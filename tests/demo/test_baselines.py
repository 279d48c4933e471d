"""Chance baselines on synthetic crop targets (no images): analytic references and exact cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from paidvit.constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS
from paidvit.demo.baselines import BASELINE_NAMES, CropTargets, chance_baselines
from paidvit.geometry import apparent_to_camera, encode_pose, project_points, quat_to_rotmat

K = torch.tensor(SPEEDPLUS_CAMERA_MATRIX, dtype=torch.float64)
DIST = torch.tensor(SPEEDPLUS_DIST_COEFFS, dtype=torch.float64)


def _targets(R_cam_obj, t_cam_obj, crop) -> CropTargets:
    n = len(t_cam_obj)
    Ks, dists = K.expand(n, 3, 3), DIST.expand(n, 5)
    U, r6d = encode_pose(R_cam_obj, t_cam_obj, Ks, dists, crop)
    return CropTargets(crop, Ks, dists, R_cam_obj, t_cam_obj, U, r6d)


def _positions(rng, n, depth_m) -> torch.Tensor:
    """``(n, 3)`` positions in the central part of the field of view at the given depths."""
    xy = rng.uniform(-0.15, 0.15, size=(n, 2))
    return torch.from_numpy(np.column_stack((xy, np.ones(n))) * depth_m[:, None])


def _crops(t_cam_obj, offset=0.0, side_m=1.5) -> torch.Tensor:
    """Crops of side ∝ 1/Z centred ``offset`` crop sides away from the image of the origin."""
    uv = project_points(t_cam_obj, K, DIST)
    s = K[0, 0] * side_m / t_cam_obj[:, 2]
    return torch.column_stack((uv + offset * s[:, None], s))


def _uniform(rng, n) -> CropTargets:
    R = torch.from_numpy(Rotation.random(n, random_state=rng).as_matrix())
    t = _positions(rng, n, rng.uniform(5.0, 10.0, size=n))
    return _targets(R, t, _crops(t))


def test_random_draw_of_uniform_so3_matches_the_analytic_median():
    # The angle θ of a uniform random rotation has CDF (θ − sin θ)/π: median ≈ 132.35°.
    median_deg = math.degrees(brentq(lambda x: (x - math.sin(x)) / math.pi - 0.5, 0, math.pi))
    rng = np.random.default_rng(0)
    train, test = _uniform(rng, 2000), _uniform(rng, 2000)
    result = chance_baselines(train, test, "synthetic/validation")
    assert set(result) == set(BASELINE_NAMES)
    assert result["random draw"]["E_R_deg_median"] == pytest.approx(median_deg, abs=3.0)
    assert result["mean target"]["E_R_deg_median"] > 110.0  # a fixed attitude is no better


def test_mean_target_is_exact_for_one_apparent_attitude_anywhere_in_the_image():
    rng = np.random.default_rng(1)
    n = 200
    R_app = quat_to_rotmat(torch.tensor([0.3, 0.5, -0.2, 0.7], dtype=torch.float64)).expand(n, 3, 3)
    t = _positions(rng, n, rng.uniform(4.0, 9.0, size=n))
    data = _targets(apparent_to_camera(R_app, t), t, _crops(t, offset=0.05))
    result = chance_baselines(data, data, "synthetic/validation")["mean target"]
    assert result["E_R_deg_median"] < 1e-6  # the camera rotations all differ; R_app does not
    assert result["e_t_median"] < 1e-6  # constant (Ux, Uy, Uz): the box tells everything


def test_box_centre_ray_ignores_the_box_size_and_mean_target_uses_it():
    rng = np.random.default_rng(2)
    n = 200
    t = _positions(rng, n, rng.uniform(4.0, 12.0, size=n))
    R = torch.from_numpy(Rotation.random(n, random_state=rng).as_matrix())
    data = _targets(R, t, _crops(t))  # side ∝ 1/Z: Uz constant, depth varies threefold
    result = chance_baselines(data, data, "lightbox")
    assert result["mean target"]["e_t_median"] < 0.01
    assert result["box-centre ray"]["e_t_median"] > 0.1


def test_official_thresholds_follow_the_domain():
    rng = np.random.default_rng(3)
    n = 50
    R_app = torch.eye(3, dtype=torch.float64).expand(n, 3, 3)
    t = _positions(rng, n, np.full(n, 6.0))
    data = _targets(apparent_to_camera(R_app, t), t, _crops(t))
    for domain, zeroed in (("lightbox", True), ("synthetic/validation", False)):
        score = chance_baselines(data, data, domain)["mean target"]["score_mean"]
        assert (score == 0.0) == zeroed
