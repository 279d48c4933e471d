"""In-plane (SE(2)) rotation of a view about the principal point (docs/conventions.md §7, L_se2).

Rotating the camera about its optical axis by ``θ`` turns a pose into
``R' = Rz(θ) R``, ``t' = Rz(θ) t`` and moves every pinhole pixel by the affine
``K Rz(θ) K⁻¹`` (exact for a pinhole; with lens distortion it is exact for the radial
terms when fx = fy, and off by well under a pixel for SPEED+'s tiny tangential terms).
"""

from __future__ import annotations

import torch
from torch import Tensor

from .crops import apply_affine
from .rotations import rotz


def se2_rotate_pose(
    R_cam_obj: Tensor, t_cam_obj: Tensor, theta_rad: Tensor
) -> tuple[Tensor, Tensor]:
    """Exact labels of the view rotated by ``theta_rad`` ``(...)``: ``(Rz R, Rz t)``."""
    Rz = rotz(theta_rad)
    return Rz @ R_cam_obj, (Rz @ t_cam_obj.unsqueeze(-1)).squeeze(-1)


def se2_image_affine(K: Tensor, theta_rad: Tensor) -> Tensor:
    """The 2×3 pixel affine ``(..., 2, 3)`` of the in-plane rotation: rows of ``K Rz(θ) K⁻¹``.

    Positive θ turns the image the same way ``Rz(θ)`` turns camera-frame points
    (clockwise on screen, since v points down).
    """
    M = K @ rotz(theta_rad) @ K.inverse()
    return M[..., :2, :]


def se2_rotate_crop(K: Tensor, crop: Tensor, theta_rad: Tensor) -> Tensor:
    """The crop ``(..., 3)`` of the view rolled by ``theta_rad`` ``(...)`` that holds the
    pixels of ``crop`` ``(..., 3)`` turned by θ about the crop's centre.

    Turning a crop's pixels about its centre ``c`` maps full-image pixels by
    ``u ↦ c + M (u − c)``, which is the roll ``A = se2_image_affine(K, θ)``
    (``u ↦ pp + M (u − pp)``) followed by the translation ``(I − M)(c − pp)``. The
    translation carries the rolled crop centre ``A(c)`` back onto ``c``, so the turned
    crop is the rolled view's crop ``(A(c), s)`` with the same side ``s``
    (docs/inference.md, *Test-time rotation ensembles*). ``K`` ``(..., 3, 3)``.
    """
    centre = apply_affine(se2_image_affine(K, theta_rad), crop[..., :2])
    return torch.cat((centre, crop[..., 2:]), dim=-1)
