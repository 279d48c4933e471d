"""Hand-made SPEED+ label roots and predictions near their labels (no images, milliseconds)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from paidvit.constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS
from paidvit.eval.predictions import DomainPredictions

LABEL_COUNTS = {"lightbox": 5, "sunlamp": 4}


def random_labels(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random label poses: quaternions wxyz ``(n, 4)`` and translations ``(n, 3)`` m."""
    rng = np.random.default_rng(seed)
    q_xyzw = Rotation.random(n, random_state=seed).as_quat()
    t = np.c_[rng.normal(0, 0.4, (n, 2)), rng.uniform(3.0, 10.0, n)]
    return q_xyzw[:, [3, 0, 1, 2]], t


def write_label_root(root: Path, counts: dict[str, int] = LABEL_COUNTS) -> Path:
    """camera.json plus ``<domain>/test.json`` for the given domains (same file names in each)."""
    root.mkdir(parents=True, exist_ok=True)
    camera = {"Nu": 1920, "Nv": 1200, "cameraMatrix": [list(r) for r in SPEEDPLUS_CAMERA_MATRIX],
              "distCoeffs": list(SPEEDPLUS_DIST_COEFFS)}  # fmt: skip
    (root / "camera.json").write_text(json.dumps(camera))
    for seed, (domain, n) in enumerate(counts.items()):
        q, t = random_labels(n, seed)
        entries = [{"filename": f"img{i + 1:06d}.jpg", "q_vbs2tango_true": q[i].tolist(),
                    "r_Vo2To_vbs_true": t[i].tolist()} for i in range(n)]  # fmt: skip
        (root / domain).mkdir(exist_ok=True)
        (root / domain / "test.json").write_text(json.dumps(entries))
    return root


def perturbed(domain: str, q_gt: np.ndarray, t_gt: np.ndarray, seed: int) -> DomainPredictions:
    """Predictions a few degrees and centimetres off the labels; the first one exact."""
    rng = np.random.default_rng(seed)
    n = len(q_gt)
    noise = Rotation.from_rotvec(rng.normal(0, 0.05, (n, 3)))
    q_pred = (Rotation.from_quat(q_gt[:, [1, 2, 3, 0]]) * noise).as_quat()[:, [3, 0, 1, 2]]
    t_pred = t_gt + rng.normal(0, 0.05, (n, 3))
    q_pred[0], t_pred[0] = q_gt[0], t_gt[0]
    return DomainPredictions(
        domain=domain, filenames=[f"img{i + 1:06d}.jpg" for i in range(n)],
        entries=np.arange(n), q_pred=q_pred, t_pred=t_pred, q_gt=q_gt, t_gt=t_gt,
    )  # fmt: skip
