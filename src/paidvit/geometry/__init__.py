"""Pose geometry: pure, batched, differentiable torch functions (docs/conventions.md §2, §4, §5).

Every function works on any leading dimensions, in float32 and float64. Rotations are
named by their frames (``R_cam_obj`` maps body to camera coordinates), quaternions are
scalar-first wxyz, units are metres and radians.
"""

from .camera import (
    UNDISTORT_ITERATIONS,
    normalized_to_pixels,
    pixels_to_normalized,
    project_points,
    scale_intrinsics,
    undistort_points,
)
from .crops import (
    apply_affine,
    box_from_points,
    box_iou,
    compose_affine,
    compose_affine_np,
    crop_from_box,
    crop_to_input_affine,
    crop_to_input_affine_np,
    invert_affine,
    invert_affine_np,
    invert_linear_np,
    resize_affine,
)
from .labels import pose_to_speedplus_label, speedplus_label_to_pose
from .pose_encoding import (
    ROTATION_TARGETS,
    RotationTarget,
    depth_reference_m,
    encode_pose,
    recover_pose,
    recover_translation,
)
from .rotations import (
    apparent_to_camera,
    axis_angle_to_rotmat,
    camera_to_apparent,
    geodesic_angle,
    quat_angle,
    quat_to_rotmat,
    ray_rotation,
    rot6d_to_rotmat,
    rotmat_chordal_mean,
    rotmat_to_quat,
    rotmat_to_rot6d,
    rotz,
    skew_matrix,
)
from .se2 import se2_image_affine, se2_rotate_crop, se2_rotate_pose

__all__ = [
    "UNDISTORT_ITERATIONS",
    "ROTATION_TARGETS",
    "RotationTarget",
    "apparent_to_camera",
    "apply_affine",
    "axis_angle_to_rotmat",
    "box_from_points",
    "box_iou",
    "camera_to_apparent",
    "compose_affine",
    "compose_affine_np",
    "crop_from_box",
    "crop_to_input_affine",
    "crop_to_input_affine_np",
    "depth_reference_m",
    "encode_pose",
    "geodesic_angle",
    "invert_affine",
    "invert_affine_np",
    "invert_linear_np",
    "normalized_to_pixels",
    "pixels_to_normalized",
    "pose_to_speedplus_label",
    "project_points",
    "quat_angle",
    "quat_to_rotmat",
    "ray_rotation",
    "recover_pose",
    "recover_translation",
    "resize_affine",
    "rot6d_to_rotmat",
    "rotmat_chordal_mean",
    "rotmat_to_quat",
    "rotmat_to_rot6d",
    "rotz",
    "scale_intrinsics",
    "se2_image_affine",
    "se2_rotate_crop",
    "se2_rotate_pose",
    "skew_matrix",
    "speedplus_label_to_pose",
    "undistort_points",
]
