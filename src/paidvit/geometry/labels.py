"""SPEED+ labels ↔ poses: the one place where the label convention is interpreted.

``q_vbs2tango_true`` is scalar-first ``[qw, qx, qy, qz]`` and ``R_cam_obj`` is its
ordinary (Hamilton) rotation matrix, i.e.
``scipy.spatial.transform.Rotation.from_quat([qx, qy, qz, qw]).as_matrix()``;
``r_Vo2To_vbs_true`` is ``t_cam_obj`` in metres (docs/conventions.md §2).
ESA's ``quat2dcm`` returns the
transpose of this matrix; do not use it.
"""

from __future__ import annotations

from torch import Tensor

from .rotations import quat_to_rotmat, rotmat_to_quat


def speedplus_label_to_pose(q_vbs2tango: Tensor, r_vo2to_vbs: Tensor) -> tuple[Tensor, Tensor]:
    """Label ``q`` ``(..., 4)`` wxyz and ``r`` ``(..., 3)`` metres → ``(R_cam_obj, t_cam_obj)``."""
    return quat_to_rotmat(q_vbs2tango), r_vo2to_vbs


def pose_to_speedplus_label(R_cam_obj: Tensor, t_cam_obj: Tensor) -> tuple[Tensor, Tensor]:
    """``(R_cam_obj (..., 3, 3), t_cam_obj (..., 3))`` → label ``(q wxyz (..., 4), r (..., 3))``."""
    return rotmat_to_quat(R_cam_obj), t_cam_obj
