"""L_rot: geodesic angle between the recovered and the label rotation (docs/conventions.md §7)."""

from __future__ import annotations

from torch import Tensor

from ..geometry import geodesic_angle


def rotation_loss(R_pred: Tensor, R_gt: Tensor) -> Tensor:
    """Mean geodesic angle in radians over the batch; ``R_pred``, ``R_gt`` ``(B, 3, 3)``.

    :func:`paidvit.geometry.geodesic_angle` is the ``arccos((tr(R̂ᵀR) − 1)/2)`` of
    docs/conventions.md §7
    written as ``atan2(sin, cos)``, which has a finite gradient everywhere (no clamp needed).
    """
    return geodesic_angle(R_pred, R_gt).mean()
