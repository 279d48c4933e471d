"""Intermediate targets and the parameter-free pose recovery (docs/conventions.md §5).

``U = (Ux, Uy, Uz)``: the distorted image of the body origin relative to the crop,
``Ux = (u − crop_cx)/s``, ``Uy = (v − crop_cy)/s``, and ``Uz = log(Z / Z_ref)`` with the
crop-scaled reference ``Z_ref = f̄ · D_ref / s``. The rotation target is the 6D encoding
of the apparent rotation ``R_ray(t)ᵀ R_cam_obj`` (or of ``R_cam_obj`` with
``rotation_target="camera"``). :func:`recover_pose` inverts :func:`encode_pose` exactly
and is the one function used by the loss, evaluation and the exported graph.
"""

from __future__ import annotations

from typing import Literal

import torch
from torch import Tensor

from .camera import UNDISTORT_ITERATIONS, project_points, undistort_points
from .rotations import apparent_to_camera, camera_to_apparent, rot6d_to_rotmat, rotmat_to_rot6d

RotationTarget = Literal["apparent", "camera"]
ROTATION_TARGETS: tuple[str, ...] = ("apparent", "camera")


def depth_reference_m(K: Tensor, crop: Tensor, depth_ref_m: float = 1.0) -> Tensor:
    """Crop-scaled depth reference ``Z_ref = f̄ · D_ref / s`` ``(...)`` in metres."""
    f_mean = 0.5 * (K[..., 0, 0] + K[..., 1, 1])
    return f_mean * depth_ref_m / crop[..., 2]


def _check_target(rotation_target: str) -> None:
    if rotation_target not in ROTATION_TARGETS:
        raise ValueError(
            f"rotation_target must be one of {ROTATION_TARGETS}, got {rotation_target!r}"
        )


def encode_pose(
    R_cam_obj: Tensor,
    t_cam_obj: Tensor,
    K: Tensor,
    dist: Tensor | None,
    crop: Tensor,
    depth_ref_m: float = 1.0,
    rotation_target: RotationTarget = "apparent",
) -> tuple[Tensor, Tensor]:
    """Pose → crop targets.

    Args:
        R_cam_obj: ``(..., 3, 3)``; t_cam_obj: ``(..., 3)`` metres, z > 0.
        K: ``(..., 3, 3)``; dist: ``(..., 5)`` or None; crop: ``(..., 3)`` (cx, cy, s).
    Returns:
        ``U`` ``(..., 3)`` and ``r6d`` ``(..., 6)``.
    """
    _check_target(rotation_target)
    uv = project_points(t_cam_obj, K, dist)  # distorted image of the body origin
    s = crop[..., 2]
    Ux = (uv[..., 0] - crop[..., 0]) / s
    Uy = (uv[..., 1] - crop[..., 1]) / s
    Uz = torch.log(t_cam_obj[..., 2] / depth_reference_m(K, crop, depth_ref_m))
    U = torch.stack((Ux, Uy, Uz), dim=-1)
    R = camera_to_apparent(R_cam_obj, t_cam_obj) if rotation_target == "apparent" else R_cam_obj
    return U, rotmat_to_rot6d(R)


def recover_translation(
    U: Tensor,
    K: Tensor,
    dist: Tensor | None,
    crop: Tensor,
    depth_ref_m: float = 1.0,
    iterations: int = UNDISTORT_ITERATIONS,
) -> Tensor:
    """``U`` ``(..., 3)`` → ``t_cam_obj`` ``(..., 3)`` metres (undistorting the centre)."""
    s = crop[..., 2]
    Z = depth_reference_m(K, crop, depth_ref_m) * torch.exp(U[..., 2])
    uv = torch.stack((crop[..., 0] + U[..., 0] * s, crop[..., 1] + U[..., 1] * s), dim=-1)
    xy = undistort_points(uv, K, dist, iterations)
    return torch.cat((xy * Z[..., None], Z[..., None]), dim=-1)


def recover_pose(
    U: Tensor,
    r6d: Tensor,
    K: Tensor,
    dist: Tensor | None,
    crop: Tensor,
    depth_ref_m: float = 1.0,
    rotation_target: RotationTarget = "apparent",
    iterations: int = UNDISTORT_ITERATIONS,
) -> tuple[Tensor, Tensor]:
    """Crop targets (or predictions) → ``(R_cam_obj (..., 3, 3), t_cam_obj (..., 3))``.

    Parameter-free and differentiable: exp for depth, fixed-point undistortion for the
    ray, Gram–Schmidt for the rotation (no SVD), then ``R = R_ray(t) R_app``.
    """
    _check_target(rotation_target)
    t = recover_translation(U, K, dist, crop, depth_ref_m, iterations)
    R = rot6d_to_rotmat(r6d)
    if rotation_target == "apparent":
        R = apparent_to_camera(R, t)
    return R, t
