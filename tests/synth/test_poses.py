"""Pose samplers: ranges, visibility, SO(3) uniformity, the approach corridor."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from paidvit import geometry
from paidvit.synth import (
    CorridorPoseSampler,
    UniformPoseSampler,
    keypoints_inside,
    speedplus_camera,
)
from paidvit.synth.poses import uniform_rotations

CAM = speedplus_camera((640, 400))


def _draw(sampler, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    poses = [sampler.sample(rng, CAM) for _ in range(n)]
    return np.stack([p[0] for p in poses]), np.stack([p[1] for p in poses])


def test_uniform_sampler_keeps_the_target_in_view_at_2_to_10_m():
    sampler = UniformPoseSampler()
    R, t = _draw(sampler, 100)
    dist = np.linalg.norm(t, axis=1)
    assert dist.min() >= 2.0 and dist.max() <= 10.0 and dist.max() - dist.min() > 6.0
    origin = CAM.project(t)
    assert np.all((origin >= 0) & (origin <= (CAM.width - 1, CAM.height - 1)))
    assert all(
        keypoints_inside(r, tt, CAM) >= sampler.min_keypoints_inside
        for r, tt in zip(R, t, strict=True)
    )
    np.testing.assert_allclose(
        R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )


def test_uniform_rotations_are_uniform_on_so3():
    rng = np.random.default_rng(1)
    R = uniform_rotations(rng, 3000)
    # for the Haar measure E[R] = 0 and the rotation angle has density (1 - cos θ)/π
    assert np.abs(R.mean(axis=0)).max() < 0.06
    angle = np.linalg.norm(Rotation.from_matrix(R).as_rotvec(), axis=1)
    hist, _ = np.histogram(angle, bins=4, range=(0, np.pi))
    edges = np.linspace(0, np.pi, 5)
    expected = np.diff(edges - np.sin(edges)) / np.pi * len(angle)
    assert np.all(np.abs(hist - expected) < 4 * np.sqrt(expected))


def test_corridor_sampler_stays_in_its_cone_and_range():
    sampler = CorridorPoseSampler(cone_deg=20.0, roll_deg=30.0, distance_m=(4.0, 8.0))
    R, t = _draw(sampler, 80)
    R_app = geometry.camera_to_apparent(torch.from_numpy(R), torch.from_numpy(t)).numpy()
    # the nominal (0, 1, 0, 0) turns body +z towards the camera: apparent -z
    facing = R_app[:, :, 2] @ np.array((0.0, 0.0, -1.0))
    tilt = np.degrees(np.arccos(np.clip(facing, -1, 1)))
    assert tilt.max() <= 20.0 + 1e-9 and tilt.max() > 12.0
    dist = np.linalg.norm(t, axis=1)
    assert dist.min() >= 4.0 and dist.max() <= 8.0
    assert all(keypoints_inside(r, tt, CAM) == 11 for r, tt in zip(R, t, strict=True))


def test_samplers_are_deterministic_given_the_generator():
    for sampler in (UniformPoseSampler(), CorridorPoseSampler()):
        a = sampler.sample(np.random.default_rng(9), CAM)
        b = sampler.sample(np.random.default_rng(9), CAM)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
