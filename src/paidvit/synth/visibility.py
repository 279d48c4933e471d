"""Which Tango keypoints a camera can see: in the image and not hidden by the body.

A keypoint is *visible* when its distorted projection lies in the image and the segment
from the camera centre to it crosses no triangle of the spacecraft's mesh (ray casting,
Möller–Trumbore, against the physical mesh: rods at their true radius). Whether a visible
keypoint also stands out from the background in a given image is measured by
:func:`paidvit.synth.stats.image_counts`.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..constants import TANGO_KEYPOINTS_M
from .camera import CameraModel
from .tango import build_tango_mesh

HIT_EPS = 1e-4
"""A hit within this fraction of the segment's end is the keypoint's own surface."""


@lru_cache(maxsize=1)
def _triangles_obj() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(v0, e1, e2)``, each ``(T, 3)`` float64: the non-degenerate mesh triangles' first
    vertices and edge vectors, body frame (m)."""
    tris = build_tango_mesh().positions.astype(np.float64).reshape(-1, 3, 3)
    e1, e2 = tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    keep = np.linalg.norm(np.cross(e1, e2), axis=1) > 1e-12
    return tris[keep, 0], e1[keep], e2[keep]


def segment_hits(origin: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """``(N,)`` bool: whether the segment ``origin`` → ``ends[i]`` crosses a mesh triangle
    before its end (body frame, m; Möller–Trumbore).

    Args:
        origin: ``(3,)`` the segments' common start.
        ends: ``(N, 3)`` their ends.
    """
    v0, e1, e2 = _triangles_obj()
    d = (ends - origin)[:, None, :]  # (N, 1, 3); the end is at s = 1
    p = np.cross(d, e2[None])  # (N, T, 3)
    det = (p * e1).sum(-1)  # (N, T)
    ok = np.abs(det) > 1e-12
    inv = 1.0 / np.where(ok, det, 1.0)
    o = origin - v0  # (T, 3)
    q = np.cross(o, e1)  # (T, 3)
    u = (o * p).sum(-1) * inv
    v = (d * q).sum(-1) * inv
    s = (e2 * q).sum(-1) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (s > HIT_EPS) & (s < 1.0 - HIT_EPS)
    return hit.any(axis=1)


def keypoint_visibility(
    R_cam_obj: np.ndarray, t_cam_obj: np.ndarray, camera: CameraModel
) -> tuple[np.ndarray, np.ndarray]:
    """The 11 keypoints' pixels ``(11, 2)`` (distorted) and whether each is visible ``(11,)``."""
    keypoints = np.asarray(TANGO_KEYPOINTS_M)
    x_cam = keypoints @ R_cam_obj.T + t_cam_obj
    uv = camera.project(x_cam)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= camera.width - 1)
    inside &= (uv[:, 1] >= 0) & (uv[:, 1] <= camera.height - 1) & (x_cam[:, 2] > 0)
    camera_obj = -R_cam_obj.T @ t_cam_obj  # the camera centre in the body frame
    return uv, inside & ~segment_hits(camera_obj, keypoints)
