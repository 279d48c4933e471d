"""Chance baselines: what a model that learned nothing from the pixels would score.

Every baseline sees the same test crops as the model (the ground-truth box, pad
``data.pad``, as in validation) and turns a constant or random pose-head output into a
pose with the one recovery function, :func:`paidvit.geometry.recover_pose`, so a model
and its baselines are scored identically (:func:`paidvit.metrics.speed_score`):

* ``mean target`` — the training mean of the 9 pose-head targets ``[U, r6d]`` for every
  image: the *predict-the-mean plateau* of a regressor. Its translation uses the box
  (centre and size) and nothing else; its rotation is one fixed attitude.
* ``random draw`` — the targets of a random training crop: a guess from the training
  pose distribution (the expected error of a random attitude within it).
* ``box-centre ray`` — the training-mean depth along the ray through the crop centre,
  ignoring the box size (the weaker translation baseline).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..data import PoseDataset
from ..eval.predictions import official_thresholds
from ..geometry import depth_reference_m, recover_pose, rotmat_to_quat
from ..metrics import speed_score

BASELINE_NAMES: tuple[str, ...] = ("mean target", "random draw", "box-centre ray")


@dataclass(frozen=True)
class CropTargets:
    """Test-mode crops of N images with their labels and targets (float64).

    Attributes:
        crop: ``(N, 3)`` ``(crop_cx, crop_cy, s)`` full-image pixels. K: ``(N, 3, 3)``.
        dist: ``(N, 5)``. R_cam_obj: ``(N, 3, 3)``; t_cam_obj: ``(N, 3)`` metres.
        U: ``(N, 3)`` and r6d: ``(N, 6)`` the :func:`~paidvit.geometry.encode_pose` targets.
    """

    crop: Tensor
    K: Tensor
    dist: Tensor
    R_cam_obj: Tensor
    t_cam_obj: Tensor
    U: Tensor
    r6d: Tensor

    def __len__(self) -> int:
        return int(self.crop.shape[0])


def crop_targets(dataset: PoseDataset, limit: int | None = None, seed: int = 0) -> CropTargets:
    """The crops and targets of ``dataset`` (at most ``limit`` samples, drawn with ``seed``).

    ``dataset`` should be in test mode (``train=False``): the validation crop.
    """
    n = len(dataset)
    indices = np.arange(n)
    if limit is not None and limit < n:
        indices = np.sort(np.random.default_rng(seed).choice(n, size=limit, replace=False))
    names = ("crop", "K", "dist", "R_cam_obj", "t_cam_obj", "U", "r6d")
    views = [dataset[int(i)]["plain"] for i in indices]
    return CropTargets(**{k: torch.stack([v[k] for v in views]).to(torch.float64) for k in names})


def _scores(
    test: CropTargets, U: Tensor, r6d: Tensor, domain: str, rotation_target: str, depth_ref_m: float
) -> dict[str, float]:
    """Score the pose-head outputs ``U (N, 3)``, ``r6d (N, 6)`` on ``test`` (summary dict)."""
    R, t = recover_pose(U, r6d, test.K, test.dist, test.crop, depth_ref_m, rotation_target)
    summary = speed_score(
        rotmat_to_quat(R).numpy(),
        t.numpy(),
        rotmat_to_quat(test.R_cam_obj).numpy(),
        test.t_cam_obj.numpy(),
        apply_thresholds=official_thresholds(domain),
    ).summary()
    return summary


def _mean_target(train: CropTargets, test: CropTargets) -> tuple[Tensor, Tensor]:
    n = len(test)
    return train.U.mean(0).expand(n, 3), train.r6d.mean(0).expand(n, 6)


def _random_draw(train: CropTargets, test: CropTargets, seed: int) -> tuple[Tensor, Tensor]:
    j = torch.from_numpy(np.random.default_rng(seed).integers(len(train), size=len(test)))
    return train.U.mean(0).expand(len(test), 3), train.r6d[j]


def _box_centre_ray(
    train: CropTargets, test: CropTargets, depth_ref_m: float
) -> tuple[Tensor, Tensor]:
    """``Ux = Uy = 0`` and ``Uz`` of the training-mean depth for each test crop's Z_ref."""
    z_mean = train.t_cam_obj[:, 2].mean()
    Uz = torch.log(z_mean / depth_reference_m(test.K, test.crop, depth_ref_m))  # (N,)
    U = torch.stack((torch.zeros_like(Uz), torch.zeros_like(Uz), Uz), dim=-1)
    return U, train.r6d.mean(0).expand(len(test), 6)


def chance_baselines(
    train: CropTargets,
    test: CropTargets,
    domain: str,
    *,
    rotation_target: str = "apparent",
    depth_ref_m: float = 1.0,
    seed: int = 0,
) -> dict[str, dict[str, float]]:
    """Each baseline of :data:`BASELINE_NAMES` → its score summary on ``test``.

    The summaries are :meth:`paidvit.metrics.PoseScores.summary` dicts (``E_R_deg_median``,
    ``e_t_median``, ``score_mean``, ...) under the domain's protocol (official thresholds on
    lightbox and sunlamp, off on synthetic validation).
    """
    outputs: dict[str, Callable[[], tuple[Tensor, Tensor]]] = {
        "mean target": lambda: _mean_target(train, test),
        "random draw": lambda: _random_draw(train, test, seed),
        "box-centre ray": lambda: _box_centre_ray(train, test, depth_ref_m),
    }
    return {
        name: _scores(test, *make(), domain, rotation_target, depth_ref_m)
        for name, make in outputs.items()
    }
