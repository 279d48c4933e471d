"""Hand-made SPEED+ label roots and predictions near their labels (no images, milliseconds)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from paidvit.constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS
from paidvit.eval.predictions import DomainPredictions
from tests.checkpoints import write_random_checkpoint as write_random_checkpoint_of
from tests.models.synthetic import TINY_OVERRIDES as MODEL_TINY_OVERRIDES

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
    camera = {
        "Nu": 1920,
        "Nv": 1200,
        "cameraMatrix": [list(r) for r in SPEEDPLUS_CAMERA_MATRIX],
        "distCoeffs": list(SPEEDPLUS_DIST_COEFFS),
    }
    (root / "camera.json").write_text(json.dumps(camera))
    for seed, (domain, n) in enumerate(counts.items()):
        q, t = random_labels(n, seed)
        entries = [
            {
                "filename": f"img{i + 1:06d}.jpg",
                "q_vbs2tango_true": q[i].tolist(),
                "r_Vo2To_vbs_true": t[i].tolist(),
            }
            for i in range(n)
        ]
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
        domain=domain,
        filenames=[f"img{i + 1:06d}.jpg" for i in range(n)],
        entries=np.arange(n),
        q_pred=q_pred,
        t_pred=t_pred,
        q_gt=q_gt,
        t_gt=t_gt,
    )


TINY_OVERRIDES = (*MODEL_TINY_OVERRIDES, "data.num_workers=0", "eval.batch_size=8")
"""Any stage config on a CPU-tiny model: ViT-Ti/16 at 32×32 (a 2×2 patch grid), small heads."""


def write_random_checkpoint(path: Path, config: str, seed: int, with_ema: bool = True) -> Path:
    """A random-init checkpoint of ``config`` + :data:`TINY_OVERRIDES` (the trainer's writer).

    With ``with_ema`` the EMA weights are a second, differently seeded model, so the
    two weight sets give different predictions.
    """
    return write_random_checkpoint_of(
        path, config, TINY_OVERRIDES, seed=seed, with_ema=with_ema, step=3
    )
