"""Rotation representations: quaternions (wxyz), matrices, the 6D encoding, angles.

All functions are pure torch, batched over any leading dimensions, work in float32 and
float64 and are differentiable. Conventions (docs/conventions.md §2):

* quaternions are scalar-first ``(w, x, y, z)``, Hamilton, sign free;
* the 6D encoding (Zhou et al.) is the first two **columns** of R, stored as
  ``(R[:, 0], R[:, 1])`` i.e. ``[R00, R10, R20, R01, R11, R21]``;
* a rotation ``R_a_b`` maps coordinates in frame b to frame a.
"""

from __future__ import annotations

import torch
from torch import Tensor


def _normalize(v: Tensor, eps: float = 1e-12) -> Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp_min(eps)


def quat_to_rotmat(q_wxyz: Tensor) -> Tensor:
    """Unit quaternion ``(..., 4)`` (wxyz, normalised here) → rotation matrix ``(..., 3, 3)``."""
    q = _normalize(q_wxyz)
    w, x, y, z = q.unbind(-1)
    rows = (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )  # fmt: skip
    return torch.stack(rows, dim=-1).unflatten(-1, (3, 3))


def rotmat_to_quat(R: Tensor) -> Tensor:
    """Rotation matrix ``(..., 3, 3)`` → unit quaternion ``(..., 4)`` wxyz with ``w >= 0``.

    Shepperd's method: of the four candidate solutions the one with the largest
    denominator is taken, so the result is accurate everywhere (also near 180°).
    """
    m = R
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    tr = m00 + m11 + m22
    # Four candidates, each (..., 4) up to the positive factor 4*q_k.
    cand = torch.stack(
        (
            torch.stack(
                (
                    1 + tr,
                    m[..., 2, 1] - m[..., 1, 2],
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 1, 0] - m[..., 0, 1],
                ),
                -1,
            ),
            torch.stack(
                (
                    m[..., 2, 1] - m[..., 1, 2],
                    1 + m00 - m11 - m22,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                ),
                -1,
            ),
            torch.stack(
                (
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 0, 1] + m[..., 1, 0],
                    1 - m00 + m11 - m22,
                    m[..., 1, 2] + m[..., 2, 1],
                ),
                -1,
            ),
            torch.stack(
                (
                    m[..., 1, 0] - m[..., 0, 1],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1 - m00 - m11 + m22,
                ),
                -1,
            ),
        ),
        dim=-2,
    )  # (..., 4, 4): candidate k in row k, its k-th entry is 4*q_k^2
    diag = torch.stack((1 + tr, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22), -1)
    best = diag.argmax(dim=-1, keepdim=True)  # (..., 1)
    q = torch.gather(cand, -2, best.unsqueeze(-1).expand(*best.shape[:-1], 1, 4)).squeeze(-2)
    q = _normalize(q)
    return torch.where(q[..., :1] < 0, -q, q)


def rot6d_to_rotmat(r6d: Tensor) -> Tensor:
    """6D encoding ``(..., 6)`` = two column vectors → rotation ``(..., 3, 3)`` (Gram–Schmidt).

    ``b1 = n(a1)``, ``b2 = n(a2 - (b1·a2) b1)``, ``b3 = b1 × b2``, ``R = [b1 b2 b3]`` as
    **columns**. No SVD, so it exports to ONNX.
    """
    a1, a2 = r6d[..., :3], r6d[..., 3:]
    b1 = _normalize(a1)
    b2 = _normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1)
    b3 = torch.linalg.cross(b1, b2, dim=-1)
    return torch.stack((b1, b2, b3), dim=-1)  # columns


def rotmat_to_rot6d(R: Tensor) -> Tensor:
    """Rotation ``(..., 3, 3)`` → 6D encoding ``(..., 6)``: first two columns, column-major."""
    return torch.cat((R[..., :, 0], R[..., :, 1]), dim=-1)


def geodesic_angle(R1: Tensor, R2: Tensor) -> Tensor:
    """Angle in radians ``(...)`` of the relative rotation ``R1ᵀ R2`` for ``(..., 3, 3)`` inputs.

    Computed as ``atan2(sin θ, cos θ)`` from the skew and trace parts, which is accurate
    for small angles and has a finite gradient everywhere, including exactly at 0 and π
    (the arccos form has an infinite slope there).
    """
    Rr = R1.transpose(-1, -2) @ R2
    cos = 0.5 * (Rr[..., 0, 0] + Rr[..., 1, 1] + Rr[..., 2, 2] - 1)
    skew = torch.stack(
        (
            Rr[..., 2, 1] - Rr[..., 1, 2],
            Rr[..., 0, 2] - Rr[..., 2, 0],
            Rr[..., 1, 0] - Rr[..., 0, 1],
        ),
        dim=-1,
    )
    eps = torch.finfo(R1.dtype).tiny ** 0.5
    sq = (skew * skew).sum(-1)
    sin = 0.5 * ((sq + eps).sqrt() - eps**0.5)  # exact 0 at 0; finite gradient
    return torch.atan2(sin, cos)


def quat_angle(q1_wxyz: Tensor, q2_wxyz: Tensor) -> Tensor:
    """Angle in radians ``(...)`` between two quaternion rotations, ``2 acos |⟨q1, q2⟩|``.

    Invariant to the sign of either quaternion; the inputs are normalised here.
    """
    dot = (_normalize(q1_wxyz) * _normalize(q2_wxyz)).sum(-1).abs().clamp(max=1.0)
    return 2 * torch.acos(dot)


def skew_matrix(v: Tensor) -> Tensor:
    """Cross-product matrix ``[v]×`` ``(..., 3, 3)`` of ``v`` ``(..., 3)``."""
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack((o, -z, y, z, o, -x, -y, x, o), dim=-1).unflatten(-1, (3, 3))


def axis_angle_to_rotmat(axis_angle: Tensor) -> Tensor:
    """Rotation vector ``(..., 3)`` (axis × angle in radians) → rotation ``(..., 3, 3)``."""
    theta = axis_angle.norm(dim=-1, keepdim=True)
    k = axis_angle / theta.clamp_min(1e-12)
    K = skew_matrix(k)
    s, c = torch.sin(theta)[..., None], torch.cos(theta)[..., None]
    eye = torch.eye(3, dtype=axis_angle.dtype, device=axis_angle.device)
    return eye + s * K + (1 - c) * (K @ K)


def rotz(theta_rad: Tensor) -> Tensor:
    """Rotation ``(..., 3, 3)`` by ``theta_rad`` ``(...)`` about the camera's optical axis (z)."""
    c, s = torch.cos(theta_rad), torch.sin(theta_rad)
    o, one = torch.zeros_like(c), torch.ones_like(c)
    return torch.stack((c, -s, o, s, c, o, o, o, one), dim=-1).unflatten(-1, (3, 3))


def ray_rotation(direction: Tensor) -> Tensor:
    """Minimal rotation ``R_ray`` ``(..., 3, 3)`` taking the optical axis ẑ onto ``direction``.

    ``direction`` ``(..., 3)`` need not be unit; it must have a positive z component
    (the target in front of the camera). Axis ``ẑ × d̂``, angle ``acos(ẑ · d̂)``, written
    in the Rodrigues form ``I + [v]× + [v]×² / (1 + c)`` that is smooth at d̂ = ẑ.
    """
    d = _normalize(direction)
    v = torch.stack((-d[..., 1], d[..., 0], torch.zeros_like(d[..., 0])), dim=-1)  # ẑ × d
    c = d[..., 2]
    V = skew_matrix(v)
    eye = torch.eye(3, dtype=d.dtype, device=d.device)
    return eye + V + (V @ V) / (1 + c)[..., None, None]


def rotmat_chordal_mean(R: Tensor) -> Tensor:
    """Chordal L2 mean ``(..., 3, 3)`` of the rotations ``R (..., N, 3, 3)``.

    The rotation nearest (in the Frobenius norm) to their arithmetic mean ``M``, which is
    the minimiser of ``Σ_i ‖Q − R_i‖²_F`` over rotations ``Q``: with the SVD
    ``M = U S Vᵀ``, ``Q = U diag(1, 1, det(U Vᵀ)) Vᵀ`` (the determinant correction keeps
    ``Q`` a rotation when ``U Vᵀ`` is a reflection). An averaging step, not a decoding
    of network outputs, so the SVD is fine here. Unique when ``M`` has rank ≥ 2 (the
    rotations are not spread evenly around a full circle).
    """
    M = R.mean(dim=-3)
    U, _, Vh = torch.linalg.svd(M)
    det = torch.linalg.det(U @ Vh)
    one = torch.ones_like(det)
    return U @ torch.diag_embed(torch.stack((one, one, det), dim=-1)) @ Vh


def camera_to_apparent(R_cam_obj: Tensor, t_cam_obj: Tensor) -> Tensor:
    """Apparent (allocentric) rotation ``R_ray(t)ᵀ R_cam_obj`` ``(..., 3, 3)`` (conventions §5)."""
    return ray_rotation(t_cam_obj).transpose(-1, -2) @ R_cam_obj


def apparent_to_camera(R_app: Tensor, t_cam_obj: Tensor) -> Tensor:
    """Camera-frame rotation ``R_ray(t) R_app`` ``(..., 3, 3)``; inverse of camera_to_apparent."""
    return ray_rotation(t_cam_obj) @ R_app
