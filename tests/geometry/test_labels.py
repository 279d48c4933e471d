"""The SPEED+ label convention, pinned by projecting the Tango keypoints."""

from __future__ import annotations

import cv2
import numpy as np
import torch
from scipy.spatial.transform import Rotation

from paidvit import geometry as g
from paidvit.constants import TANGO_KEYPOINTS_M

from .conftest import speedplus_camera

# A label written as in SPEED+'s train.json.
LABEL = {
    "filename": "img000001.jpg",
    "q_vbs2tango_true": [-0.4190, 0.6011, -0.5743, 0.3655],
    "r_Vo2To_vbs_true": [-0.2114, 0.1512, 6.4187],
}


def test_label_projection_matches_scipy_and_opencv():
    q = torch.tensor(LABEL["q_vbs2tango_true"], dtype=torch.float64)
    r = torch.tensor(LABEL["r_Vo2To_vbs_true"], dtype=torch.float64)
    R_cam_obj, t_cam_obj = g.speedplus_label_to_pose(q, r)
    K, dist = speedplus_camera()
    kp = torch.tensor(TANGO_KEYPOINTS_M, dtype=torch.float64)
    uv = g.project_points(kp @ R_cam_obj.T + t_cam_obj, K, dist).numpy()

    # Independent reference: scipy (scalar-last) rotation and OpenCV projection.
    qw, qx, qy, qz = LABEL["q_vbs2tango_true"]
    R_ref = Rotation.from_quat([qx, qy, qz, qw]).as_matrix()
    rvec, _ = cv2.Rodrigues(R_ref)
    ref, _ = cv2.projectPoints(
        np.asarray(TANGO_KEYPOINTS_M),
        rvec,
        np.asarray(LABEL["r_Vo2To_vbs_true"]),
        K.numpy(),
        dist.numpy(),
    )
    np.testing.assert_allclose(uv, ref[:, 0], atol=1e-6)
    # The transposed matrix (what ESA's quat2dcm returns) would land elsewhere.
    wrong, _ = cv2.projectPoints(
        np.asarray(TANGO_KEYPOINTS_M),
        cv2.Rodrigues(R_ref.T)[0],
        np.asarray(LABEL["r_Vo2To_vbs_true"]),
        K.numpy(),
        dist.numpy(),
    )
    assert np.abs(wrong[:, 0] - uv).max() > 50


def test_label_round_trip():
    q = torch.tensor(LABEL["q_vbs2tango_true"], dtype=torch.float64)
    q = q / q.norm()
    r = torch.tensor(LABEL["r_Vo2To_vbs_true"], dtype=torch.float64)
    q2, r2 = g.pose_to_speedplus_label(*g.speedplus_label_to_pose(q, r))
    torch.testing.assert_close(q2 * torch.sign(q2 @ q), q)
    torch.testing.assert_close(r2, r)
