"""Test-time rotation ensembles (``--tta K``): K in-plane turns of a crop, mapped back, averaged.

Member ``j`` of ``K`` (angle ``θ_j = 2πj/K``, member 0 the crop itself):

1. its input is the crop input turned by ``θ_j`` about its centre (positive θ turns the
   image the way ``Rz(θ)`` turns camera-frame points: clockwise on screen, v down);
   multiples of 90° are exact pixel permutations (``torch.rot90``), other angles are
   resampled bilinearly and the corners that come from outside the crop are black;
2. that input *is* a view of the training's SE(2) family: turning a crop about its
   centre ``c`` is the principal-point roll ``A = K Rz(θ) K⁻¹`` followed by the
   translation ``(I − M)(c − pp)`` (``M`` the linear part of ``A``), which carries the
   rolled crop centre ``A(c)`` back onto ``c``; so the member is the rolled view's crop
   ``(A(c), s)`` (:func:`paidvit.geometry.se2_rotate_crop`) with the same ``K`` and
   distortion, and its prediction is recovered there;
3. the recovered ``(R', t')`` is mapped back with the training's label transform
   ``R = Rz(θ)ᵀ R'``, ``t = Rz(θ)ᵀ t'`` (:func:`paidvit.geometry.se2_rotate_pose`).

The members are combined in the frame of the original crop: the rotation is their chordal
L2 mean (:func:`paidvit.geometry.rotmat_chordal_mean`), the translation their mean, and
the 9 pose outputs are re-encoded for the original crop. With NLL the variance of each
output follows the law of total variance over the K members,
``σ² = mean_j σ_j² + var_j(y_j)``: ``σ_j²`` is member j's predicted variance mapped into
the original crop's outputs (``(Ux, Uy)`` turn with ``M⁻¹``, each 6D column with
``Rz(θ)ᵀ``, ``Uz`` is unchanged; the diagonal of the mapped covariance), ``y_j`` member
j's mapped-back pose re-encoded for the original crop.

The geometry is exact up to what the training's own SE(2) views neglect (the pinhole
roll applied to the distorted image: SPEED+'s tangential terms) and ``fx ≠ fy`` (the
crop turns by a pure pixel rotation, the roll by ``M``); docs/inference.md gives the
sizes. ``K = 1`` never enters this module: it is the plain path, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..config_bounds import Interval
from ..constants import MAX_TTA
from ..errors import UserError
from ..geometry import (
    encode_pose,
    rotmat_chordal_mean,
    rotz,
    se2_image_affine,
    se2_rotate_crop,
    se2_rotate_pose,
)

TTA_RANGE = Interval(1, MAX_TTA)
"""Valid ensemble sizes K (1 = no ensemble)."""


def check_tta(k: object, what: str = "--tta") -> int:
    """``k`` as an ensemble size; :class:`UserError` unless an integer in :data:`TTA_RANGE`."""
    if isinstance(k, bool) or not isinstance(k, int) or not TTA_RANGE.contains(k):
        raise UserError(f"{what} must be {TTA_RANGE.describe(True)}, got {k!r}")
    return k


def tta_angles(k: int, dtype: torch.dtype = torch.float64) -> Tensor:
    """The K angles ``2πj/K`` ``(K,)`` radians, j = 0 … K−1."""
    return torch.arange(k, dtype=dtype) * (2 * math.pi / k)


def _quarter_turns(j: int, k: int) -> int | None:
    """How many 90° turns member ``j`` of ``k`` is, or None when not a multiple of 90°."""
    return (4 * j) // k if (4 * j) % k == 0 else None


def rotate_about_centre(x: Tensor, theta_rad: float, fill: Tensor) -> Tensor:
    """``x (B, C, S, S)`` turned by ``theta_rad`` about its centre; outside = ``fill (C,)``.

    Output pixel ``p`` shows input pixel ``c + R(θ)ᵀ (p − c)`` (``R(θ) = [[cos, −sin],
    [sin, cos]]`` on ``(u, v)``); bilinear, pixel centres as ``align_corners=False``.
    """
    B = x.shape[0]
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    theta = x.new_tensor([[c, s, 0.0], [-s, c, 0.0]]).expand(B, 2, 3)
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    offset = fill.to(x).view(1, -1, 1, 1)
    return F.grid_sample(x - offset, grid, mode="bilinear", align_corners=False) + offset


def rotated_inputs(x: Tensor, k: int, fill: Tensor) -> Tensor:
    """The K members' inputs ``(B·K, C, S, S)``, image-major (member j of image b at
    ``b·K + j``), from crop inputs ``x (B, C, S, S)``; ``fill (C,)`` for the corners."""
    members = []
    for j, angle in enumerate(tta_angles(k).tolist()):
        turns = _quarter_turns(j, k)
        if turns == 0:
            members.append(x)
        elif turns is not None:  # +90° turns clockwise on screen: rot90 from W towards H
            members.append(torch.rot90(x, turns, dims=(-1, -2)))
        else:
            members.append(rotate_about_centre(x, angle, fill))
    return torch.stack(members, dim=1).flatten(0, 1)


@dataclass
class EnsemblePose:
    """The combined pose of B crops, in the frame of the original crops (float64).

    Attributes:
        R_cam_obj: ``(B, 3, 3)`` chordal mean; t_cam_obj: ``(B, 3)`` metres, the mean.
        pose: ``(B, 9)`` the combined pose re-encoded as the original crop's outputs.
        pose_logvar: ``(B, 9)`` log of the total variance (NLL models), or None.
    """

    R_cam_obj: Tensor
    t_cam_obj: Tensor
    pose: Tensor
    pose_logvar: Tensor | None


def member_output_map(K: Tensor, angles: Tensor) -> Tensor:
    """``L (B, K', 9, 9)``: member outputs (rolled crop) → original crop outputs, to first order.

    ``K (B, 3, 3)``, ``angles (K',)``. Block-diagonal: ``M⁻¹`` on ``(Ux, Uy)``, 1 on
    ``Uz``, ``Rz(θ)ᵀ`` on each 6D column (the apparent and the camera rotation both turn
    by ``Rz(θ)`` under the roll).
    """
    B, n = K.shape[0], angles.shape[0]
    theta = angles.to(K).expand(B, n)
    M_inv = torch.linalg.inv(se2_image_affine(K[:, None], theta)[..., :2])  # (B, n, 2, 2)
    Rz_T = rotz(theta).transpose(-1, -2)  # (B, n, 3, 3)
    L = K.new_zeros(B, n, 9, 9)
    L[..., :2, :2] = M_inv
    L[..., 2, 2] = 1.0
    L[..., 3:6, 3:6] = Rz_T
    L[..., 6:9, 6:9] = Rz_T
    return L


def combine_members(
    model: nn.Module,
    pose: Tensor,
    pose_logvar: Tensor | None,
    K: Tensor,
    dist: Tensor | None,
    crops: Tensor,
) -> EnsemblePose:
    """Recover, map back and combine the members of :func:`rotated_inputs`.

    Args:
        model: its ``recover`` and ``rotation_target`` / ``depth_ref_m`` are used.
        pose: ``(B·K, 9)`` member outputs (image-major); pose_logvar: the same or None.
        K: ``(B, 3, 3)``; dist: ``(B, 5)`` or None; crops: ``(B, 3)`` the original crops.
    """
    B = crops.shape[0]
    n = pose.shape[0] // B
    angles = tta_angles(n).to(crops)
    theta = angles.expand(B, n)
    Kn = K[:, None].expand(B, n, 3, 3)
    dist_n = None if dist is None else dist[:, None].expand(B, n, 5)
    rolled = se2_rotate_crop(Kn, crops[:, None].expand(B, n, 3), theta)  # (B, n, 3)
    R_rolled, t_rolled = model.recover(pose.to(crops).view(B, n, 9), Kn, dist_n, rolled)
    R_members, t_members = se2_rotate_pose(R_rolled, t_rolled, -theta)  # (B, n, 3, 3), (B, n, 3)
    R, t = rotmat_chordal_mean(R_members), t_members.mean(dim=1)
    encode = {"depth_ref_m": model.depth_ref_m, "rotation_target": model.rotation_target}
    U, r6d = encode_pose(R, t, K, dist, crops, **encode)
    logvar = None
    if pose_logvar is not None:
        crops_n = crops[:, None].expand(B, n, 3)
        U_j, r6d_j = encode_pose(R_members, t_members, Kn, dist_n, crops_n, **encode)
        spread = torch.cat((U_j, r6d_j), dim=-1).var(dim=1, unbiased=False)  # (B, 9)
        var_j = pose_logvar.to(crops).view(B, n, 9).exp()
        within = (member_output_map(K, angles).square() @ var_j.unsqueeze(-1)).squeeze(-1)
        logvar = torch.log(within.mean(dim=1) + spread)
    return EnsemblePose(R, t, torch.cat((U, r6d), dim=-1), logvar)


@dataclass(frozen=True)
class RotationEnsemble:
    """A K-member rotation ensemble for crops normalised with ``mean``/``std``.

    ``fill`` is the normalised value of a black pixel, what the corners of a crop turned
    by a non-multiple of 90° show (as outside the image in a crop).
    """

    k: int
    fill: tuple[float, ...]

    @classmethod
    def for_normalisation(cls, k: int, mean: tuple[float, ...], std: tuple[float, ...]):
        check_tta(k)
        return cls(k, tuple(-m / s for m, s in zip(mean, std, strict=True)))

    def inputs(self, x: Tensor) -> Tensor:
        """``(B, C, S, S)`` crop inputs → ``(B·K, C, S, S)`` member inputs."""
        return rotated_inputs(x, self.k, torch.tensor(self.fill, dtype=x.dtype))

    def combine(self, model, pose, pose_logvar, K, dist, crops) -> EnsemblePose:
        """:func:`combine_members` (float64 on the crops' device)."""
        return combine_members(model, pose, pose_logvar, K, dist, crops)
