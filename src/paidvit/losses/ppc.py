"""L_ppc: projected pose consistency between a fully augmented view and its weak teacher.

Conventions: docs/conventions.md §7.
"""

from __future__ import annotations

from torch import Tensor

from .keypoints import pose_consistency


def ppc_loss(
    R_student: Tensor, t_student: Tensor, R_weak: Tensor, t_weak: Tensor,
    K: Tensor, dist: Tensor | None, crop: Tensor, beta: float, scale: str = "crop",
    split: bool = False,
) -> Tensor:  # fmt: skip
    """Keypoint disagreement of the fully augmented (student) view's pose with the weak
    view's (the teacher).

    Both poses ``R (B, 3, 3)``, ``t (B, 3)`` belong to the same geometric crop
    (``K (B, 3, 3)``, ``dist (B, 5)``, ``crop (B, 3)``); the 11 Tango keypoints are
    projected with each and their difference, divided by the crop side, is penalised by
    a Smooth-L1 (``beta`` in crop sides). The weak view is a stop-gradient teacher.
    ``scale`` and ``split``: :func:`~paidvit.losses.keypoints.pose_consistency`.
    """
    return pose_consistency(R_student, t_student, R_weak, t_weak, K, dist, crop[:, 2], beta,
                            scale, split)  # fmt: skip
