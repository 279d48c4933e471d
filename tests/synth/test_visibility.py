"""Keypoint visibility: in the image and not hidden by the body (ray casting)."""

from __future__ import annotations

import numpy as np

from paidvit.synth import speedplus_camera
from paidvit.synth.visibility import keypoint_visibility, segment_hits

CAMERA = speedplus_camera((640, 400))
T_CAM_OBJ = np.array([0.0, 0.0, 6.0])


def test_looking_at_the_solar_panel_hides_the_bottom_corners():
    R_cam_obj = np.diag([1.0, -1.0, -1.0])  # body +z (the panel's cells) towards the camera
    _, visible = keypoint_visibility(R_cam_obj, T_CAM_OBJ, CAMERA)
    np.testing.assert_array_equal(visible, [1, 1, 1, 1, 0, 0, 0, 0, 1, 1, 1])


def test_looking_from_below_hides_the_panel_corners():
    _, visible = keypoint_visibility(np.eye(3), T_CAM_OBJ, CAMERA)
    np.testing.assert_array_equal(visible, [0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1])


def test_keypoints_outside_the_image_are_not_visible():
    uv, visible = keypoint_visibility(np.eye(3), np.array([3.0, 0.0, 6.0]), CAMERA)
    assert np.all(uv[:, 0] > CAMERA.width - 1) and not visible.any()


def test_a_segment_through_the_body_hits_it_and_one_beside_it_does_not():
    origin = np.array([0.0, 0.0, -5.0])
    ends = np.array([[0.0, 0.0, 5.0], [2.0, 2.0, 5.0]])
    np.testing.assert_array_equal(segment_hits(origin, ends), [True, False])
