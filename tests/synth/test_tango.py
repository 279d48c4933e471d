"""The procedural Tango holds the 11 Tango keypoints (docs/conventions.md §3) exactly."""

from __future__ import annotations

import numpy as np

from paidvit.constants import TANGO_KEYPOINTS_M
from paidvit.synth import build_tango_mesh
from paidvit.synth.tango import BOUNDING_CENTER_M, BOUNDING_RADIUS_M, Material


def test_every_keypoint_is_a_mesh_vertex():
    mesh = build_tango_mesh()
    pos = mesh.positions.astype(np.float64)
    for k, kp in enumerate(TANGO_KEYPOINTS_M):
        d = np.linalg.norm(pos - np.asarray(kp), axis=1)
        assert d.min() < 1e-6, f"keypoint {k} {kp} is {d.min():.3g} m from the mesh"


def test_antenna_tips_are_rod_apexes_that_are_never_widened():
    mesh = build_tango_mesh()
    for kp in TANGO_KEYPOINTS_M[8:]:
        at_tip = np.linalg.norm(mesh.axis - np.asarray(kp, np.float32), axis=1) < 1e-6
        assert at_tip.any()
        assert np.all(mesh.radius[at_tip] == 0) and np.all(mesh.material[at_tip] == Material.METAL)


def test_mesh_is_well_formed():
    mesh = build_tango_mesh()
    assert mesh.positions.shape[0] % 3 == 0
    np.testing.assert_allclose(np.linalg.norm(mesh.normal, axis=1), 1.0, atol=1e-5)
    rods = mesh.radius > 0
    np.testing.assert_allclose(np.linalg.norm(mesh.radial[rods], axis=1), 1.0, atol=1e-5)
    assert set(np.unique(mesh.material).astype(int)) == {m.value for m in Material}
    reach = np.linalg.norm(mesh.positions - np.asarray(BOUNDING_CENTER_M), axis=1).max()
    assert reach < BOUNDING_RADIUS_M
    assert mesh.interleaved().shape == (mesh.positions.shape[0], 11)


def test_triangles_wind_counter_clockwise_seen_from_outside():
    """The renderer culls back faces, so every triangle must face along its normal."""
    mesh = build_tango_mesh()
    widened = mesh.axis + mesh.radial * (mesh.radius + 0.002 * (mesh.radius >= 0))[:, None]
    p = widened.reshape(-1, 3, 3).astype(np.float64)
    n = mesh.normal.reshape(-1, 3, 3).sum(axis=1)
    facing = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), n)
    assert np.all(facing > 0)
