"""Pose samplers: where the spacecraft is and how it is turned, per synthetic image.

A sampler is any object with ``sample(rng, camera) -> (R_cam_obj (3, 3), t_cam_obj (3,))``
(float64 numpy, metres) that is picklable (the generator sends it to worker processes).
Both samplers below place the body origin at a pixel drawn uniformly in the image (or its
central part), at a distance drawn uniformly in ``distance_m``, and reject poses where
fewer than ``min_keypoints_inside`` of the 11 Tango keypoints project into the image, so
the spacecraft is always mostly visible and the target never invisible.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from .. import geometry
from ..constants import TANGO_KEYPOINTS_M
from .camera import CameraModel

MAX_TRIES = 1000


class PoseSampler(Protocol):
    """Draws one label pose; must be picklable and deterministic given ``rng``."""

    def sample(
        self, rng: np.random.Generator, camera: CameraModel
    ) -> tuple[np.ndarray, np.ndarray]: ...


def keypoints_inside(R_cam_obj: np.ndarray, t_cam_obj: np.ndarray, camera: CameraModel) -> int:
    """How many of the 11 Tango keypoints project (with distortion) into the image."""
    x_cam = np.asarray(TANGO_KEYPOINTS_M) @ R_cam_obj.T + t_cam_obj  # (11, 3)
    if np.any(x_cam[:, 2] < 0.1):
        return 0
    uv = camera.project(x_cam)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= camera.width - 1)
    inside &= (uv[:, 1] >= 0) & (uv[:, 1] <= camera.height - 1)
    return int(inside.sum())


def _origin_position(
    rng: np.random.Generator, camera: CameraModel, distance_m: tuple[float, float], frac: float
) -> np.ndarray:
    """``t_cam_obj (3,)``: body origin at a uniform pixel of the central ``frac`` of the image."""
    half = 0.5 * frac * np.array((camera.width - 1, camera.height - 1))
    centre = 0.5 * np.array((camera.width - 1, camera.height - 1))
    uv = centre + rng.uniform(-half, half)
    ray = np.append(camera.pixel_rays(uv), 1.0)
    return rng.uniform(*distance_m) * ray / np.linalg.norm(ray)


def _uniform_rotation(rng: np.random.Generator) -> np.ndarray:
    """``(3, 3)`` rotation uniform on SO(3) (normalised Gaussian quaternion)."""
    q = rng.standard_normal(4)
    return geometry.quat_to_rotmat(torch.from_numpy(q)).numpy()


@dataclass(frozen=True)
class UniformPoseSampler:
    """Full-SO(3) attitudes, body origin anywhere in the image, 2–10 m (SPEED+-like).

    Attributes:
        distance_m: range of ``‖t_cam_obj‖`` in metres, drawn uniformly.
        min_keypoints_inside: poses with fewer keypoints in the image are redrawn.
        centre_fraction: the origin pixel is drawn in this central fraction of each axis.
    """

    distance_m: tuple[float, float] = (2.0, 10.0)
    min_keypoints_inside: int = 9
    centre_fraction: float = 0.95

    def sample(
        self, rng: np.random.Generator, camera: CameraModel
    ) -> tuple[np.ndarray, np.ndarray]:
        for _ in range(MAX_TRIES):
            t = _origin_position(rng, camera, self.distance_m, self.centre_fraction)
            R = _uniform_rotation(rng)
            if keypoints_inside(R, t, camera) >= self.min_keypoints_inside:
                return R, t
        raise RuntimeError(f"{self}: no acceptable pose in {MAX_TRIES} tries")


@dataclass(frozen=True)
class CorridorPoseSampler:
    """An approach corridor: attitudes in a cone around a nominal *apparent* attitude.

    The apparent rotation (SPEC §5, the attitude as seen along the line of sight) is
    ``R_app = R_tilt · Rz(ψ) · R_nominal``: ``ψ`` uniform in ``±roll_deg`` about the line
    of sight, then a tilt about a random axis perpendicular to it by an angle uniform on
    the spherical cap of half-angle ``cone_deg``. The camera-frame rotation is
    ``R_ray(t) · R_app``, so the same face is seen wherever the target is in the image.

    Attributes:
        nominal_q_app: nominal apparent attitude, wxyz. The default ``(0, 1, 0, 0)``
            (180° about x) turns body +z, the solar-panel side, towards the camera.
        cone_deg: half-angle of the attitude cone around the nominal, degrees.
        roll_deg: roll about the line of sight is uniform in ``±roll_deg``, degrees.
        distance_m: range of ``‖t_cam_obj‖`` in metres (closing in on the target).
        centre_fraction: the origin pixel is drawn in this central fraction of each axis.
        min_keypoints_inside: poses with fewer keypoints in the image are redrawn.
    """

    nominal_q_app: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 0.0)
    cone_deg: float = 30.0
    roll_deg: float = 180.0
    distance_m: tuple[float, float] = (3.0, 10.0)
    centre_fraction: float = 0.5
    min_keypoints_inside: int = 11

    def _apparent_rotation(self, rng: np.random.Generator) -> torch.Tensor:
        psi = np.deg2rad(rng.uniform(-self.roll_deg, self.roll_deg))
        cos_tilt = rng.uniform(np.cos(np.deg2rad(self.cone_deg)), 1.0)
        phi = rng.uniform(0.0, 2 * np.pi)
        axis = np.array((np.cos(phi), np.sin(phi), 0.0)) * np.arccos(cos_tilt)
        R_tilt = geometry.axis_angle_to_rotmat(torch.from_numpy(axis))
        R_roll = geometry.rotz(torch.tensor(psi, dtype=torch.float64))
        R_nom = geometry.quat_to_rotmat(torch.tensor(self.nominal_q_app, dtype=torch.float64))
        return R_tilt @ R_roll @ R_nom

    def sample(
        self, rng: np.random.Generator, camera: CameraModel
    ) -> tuple[np.ndarray, np.ndarray]:
        for _ in range(MAX_TRIES):
            t = _origin_position(rng, camera, self.distance_m, self.centre_fraction)
            R_app = self._apparent_rotation(rng)
            R = geometry.apparent_to_camera(R_app, torch.from_numpy(t)).numpy()
            if keypoints_inside(R, t, camera) >= self.min_keypoints_inside:
                return R, t
        raise RuntimeError(f"{self}: no acceptable pose in {MAX_TRIES} tries")
