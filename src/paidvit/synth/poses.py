"""Pose samplers: where the spacecraft is and how it is turned, per synthetic image.

A sampler is any object with ``sample(rng, camera) -> (R_cam_obj (3, 3), t_cam_obj (3,))``
(float64 numpy, metres) that is picklable (the generator sends it to worker processes).
Both samplers below place the body origin on a ray drawn uniformly on the (undistorted)
image plane, keeping rays whose distorted pixel falls in the image (or its central part),
at a distance drawn uniformly in ``distance_m``, and reject poses where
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

MAX_TRIES = 1024
BATCH = 16
"""Candidate poses are drawn and tested 16 at a time (one batched projection)."""


class PoseSampler(Protocol):
    """Draws one label pose; must be picklable and deterministic given ``rng``."""

    def sample(
        self, rng: np.random.Generator, camera: CameraModel
    ) -> tuple[np.ndarray, np.ndarray]: ...


def keypoints_inside(R_cam_obj: np.ndarray, t_cam_obj: np.ndarray, camera: CameraModel):
    """How many of the 11 Tango keypoints project (with distortion) into the image.

    ``R_cam_obj (..., 3, 3)``, ``t_cam_obj (..., 3)`` → int or int array ``(...)``; a pose
    with a keypoint less than 0.1 m in front of the camera counts 0.
    """
    x_cam = np.einsum("...ij,kj->...ki", R_cam_obj, np.asarray(TANGO_KEYPOINTS_M))
    x_cam = x_cam + np.asarray(t_cam_obj)[..., None, :]  # (..., 11, 3)
    in_front = np.all(x_cam[..., 2] >= 0.1, axis=-1)
    uv = camera.project(np.where(x_cam[..., 2:] >= 0.1, x_cam, 1.0))
    inside = (uv[..., 0] >= 0) & (uv[..., 0] <= camera.width - 1)
    inside &= (uv[..., 1] >= 0) & (uv[..., 1] <= camera.height - 1)
    count = np.where(in_front, inside.sum(axis=-1), 0)
    return int(count) if count.ndim == 0 else count


_RAY_BOUNDS: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray]] = {}


def _ray_bounds(camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """The box ``(lo (2,), hi (2,))`` of normalised rays that hits the image (cached)."""
    key = camera.key()
    if key not in _RAY_BOUNDS:
        w, h = camera.width - 1, camera.height - 1
        s = np.linspace(0.0, 1.0, 65)
        zero, one = np.zeros_like(s), np.ones_like(s)
        border = np.concatenate(
            [np.stack(e, 1) for e in ((s, zero), (s, one), (zero, s), (one, s))]
        )
        rays = camera.pixel_rays(border * (w, h))
        _RAY_BOUNDS[key] = (rays.min(axis=0), rays.max(axis=0))
    return _RAY_BOUNDS[key]


def _origin_positions(
    rng: np.random.Generator, camera: CameraModel, distance_m: tuple[float, float], frac: float
) -> tuple[np.ndarray, np.ndarray]:
    """``BATCH`` candidate origins ``t_cam_obj (BATCH, 3)`` and whether each is usable.

    The origin's ray is uniform on the (undistorted) image plane; it is usable when its
    distorted pixel lies in the central ``frac`` of the image on each axis. Drawing rays
    and projecting them avoids undistorting (iterative) in the sampling loop.
    """
    lo, hi = _ray_bounds(camera)
    ray = np.concatenate((rng.uniform(lo, hi, (BATCH, 2)), np.ones((BATCH, 1))), axis=1)
    distance = rng.uniform(*distance_m, (BATCH, 1))
    uv = camera.project(ray)
    centre = 0.5 * np.array((camera.width - 1, camera.height - 1))
    usable = np.all(np.abs(uv - centre) <= frac * centre, axis=1)
    return distance * ray / np.linalg.norm(ray, axis=1, keepdims=True), usable


def uniform_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """``(n, 3, 3)`` rotations uniform on SO(3) (normalised Gaussian quaternions)."""
    q = rng.standard_normal((n, 4))
    return geometry.quat_to_rotmat(torch.from_numpy(q)).numpy()


def _first_acceptable(sampler, camera, draw) -> tuple[np.ndarray, np.ndarray]:
    """The first of batches of candidates ``draw() -> (R, t, usable)`` with enough keypoints."""
    for _ in range(MAX_TRIES // BATCH):
        R, t, usable = draw()
        visible = keypoints_inside(R, t, camera) >= sampler.min_keypoints_inside
        ok = np.flatnonzero(usable & visible)
        if ok.size:
            return R[ok[0]], t[ok[0]]
    raise RuntimeError(f"{sampler}: no acceptable pose in {MAX_TRIES} tries")


@dataclass(frozen=True)
class UniformPoseSampler:
    """Full-SO(3) attitudes, body origin anywhere in the image, 2–10 m (SPEED+-like).

    Attributes:
        distance_m: range of ``‖t_cam_obj‖`` in metres, drawn uniformly (before the
            visibility test, which rejects more of the close poses).
        min_keypoints_inside: poses with fewer keypoints in the image are redrawn.
        centre_fraction: the origin pixel is drawn in this central fraction of each axis.
    """

    distance_m: tuple[float, float] = (2.0, 10.0)
    min_keypoints_inside: int = 9
    centre_fraction: float = 0.95

    def sample(
        self, rng: np.random.Generator, camera: CameraModel
    ) -> tuple[np.ndarray, np.ndarray]:
        def draw():
            t, usable = _origin_positions(rng, camera, self.distance_m, self.centre_fraction)
            return uniform_rotations(rng, BATCH), t, usable

        return _first_acceptable(self, camera, draw)


@dataclass(frozen=True)
class CorridorPoseSampler:
    """An approach corridor: attitudes in a cone around a nominal *apparent* attitude.

    The apparent rotation (docs/conventions.md §5, the attitude as seen along the line of sight) is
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

    def _apparent_rotations(self, rng: np.random.Generator) -> torch.Tensor:
        """``(BATCH, 3, 3)`` apparent rotations in the corridor."""
        psi = np.deg2rad(rng.uniform(-self.roll_deg, self.roll_deg, BATCH))
        cos_tilt = rng.uniform(np.cos(np.deg2rad(self.cone_deg)), 1.0, BATCH)
        phi = rng.uniform(0.0, 2 * np.pi, BATCH)
        axis = np.stack((np.cos(phi), np.sin(phi), np.zeros(BATCH)), axis=1)
        R_tilt = geometry.axis_angle_to_rotmat(
            torch.from_numpy(axis * np.arccos(cos_tilt)[:, None])
        )
        R_roll = geometry.rotz(torch.from_numpy(psi))
        R_nom = geometry.quat_to_rotmat(torch.tensor(self.nominal_q_app, dtype=torch.float64))
        return R_tilt @ R_roll @ R_nom

    def sample(
        self, rng: np.random.Generator, camera: CameraModel
    ) -> tuple[np.ndarray, np.ndarray]:
        def draw():
            t, usable = _origin_positions(rng, camera, self.distance_m, self.centre_fraction)
            R = geometry.apparent_to_camera(self._apparent_rotations(rng), torch.from_numpy(t))
            return R.numpy(), t, usable

        return _first_acceptable(self, camera, draw)
