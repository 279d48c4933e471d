"""L_se2: the rotated view's prediction, mapped back, must agree with the plain view's.

Conventions: docs/conventions.md §7.
"""

from __future__ import annotations

from torch import Tensor

from ..geometry import se2_rotate_pose
from .keypoints import pose_consistency


def se2_loss(
    R_rotated: Tensor, t_rotated: Tensor, theta_rad: Tensor, R_plain: Tensor, t_plain: Tensor,
    K: Tensor, dist: Tensor | None, crop: Tensor, beta: float, scale: str = "crop",
    split: bool = False,
) -> Tensor:  # fmt: skip
    """SE(2) consistency of the pose predicted on the view rotated by ``theta_rad (B,)``.

    The rotated view's pose ``(R', t')`` is mapped back to the plain camera by
    ``Rz(θ)ᵀ``: ``(Rz(θ)ᵀ R', Rz(θ)ᵀ t')``. It is compared with the plain view's pose
    by the same distance as L_ppc — the 11 Tango keypoints projected with both poses
    through the plain view's ``K (B, 3, 3)``, ``dist (B, 5)``, their difference divided
    by the plain crop side ``crop[:, 2]``, Smooth-L1 with ``beta`` in crop sides. The
    plain view (which carries the supervised terms) is the stop-gradient teacher, so
    this term trains the rotated branch towards equivariance without pulling the plain
    prediction towards the rotated one. ``scale`` and ``split``:
    :func:`~paidvit.losses.keypoints.pose_consistency`.
    """
    R_back, t_back = se2_rotate_pose(R_rotated, t_rotated, -theta_rad)
    return pose_consistency(R_back, t_back, R_plain, t_plain, K, dist, crop[:, 2], beta, scale,
                            split)  # fmt: skip
