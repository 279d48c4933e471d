"""A procedural Tango-like spacecraft whose geometry holds the 11 Tango keypoints
exactly (docs/conventions.md §3).

Body frame of SPEED+'s Tango, metres. Parts:

* the main body, a box ``x ∈ [−0.37, 0.37]``, ``y ∈ [−0.264, 0.304]``,
  ``z ∈ [0, 0.3015]`` wrapped in MLI foil; its bottom corners are keypoints 4–7;
* the top solar panel, a plate ``x ∈ [−0.37, 0.37]``, ``y ∈ [−0.385, 0.385]``,
  ``z ∈ [0.3015, 0.3215]`` with solar cells on top; its top corners are keypoints 0–3;
* three metallic rod antennas from the body sides, each ending in a short cone whose
  apex is an antenna-tip keypoint (8–10);
* two small MLI/metal boxes on the body (a star tracker and a thruster block) for
  visual detail.

The mesh is a flat triangle list. Each vertex carries its position as
``axis + radial * radius``: for antennas ``axis`` is the point on the rod's axis,
``radial`` the unit direction away from it and ``radius`` the physical rod radius (the
renderer widens rods to at least about one pixel so they never vanish from the mask);
a rod's apex ring has ``radius`` 0, so the rod ends exactly at the tip keypoint (the
renderer opens the ring to the same minimum width, closed by a flat cap centred on the
tip, which is itself a vertex). For every other vertex ``axis``
is the position and ``radial`` and ``radius`` are 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from ..constants import TANGO_KEYPOINTS_M


class Material(IntEnum):
    """Material ids of the mesh (indices into the renderer's material tables)."""

    MLI = 0
    SOLAR = 1
    PANEL = 2
    METAL = 3
    DARK = 4


BODY_LO = (-0.37, -0.264, 0.0)
BODY_HI = (0.37, 0.304, 0.3015)
PANEL_LO = (-0.37, -0.385, 0.3015)
PANEL_HI = (0.37, 0.385, 0.3215)
ANTENNA_RADIUS_M = 0.006
ANTENNA_CONE_M = 0.02
ANTENNA_SEGMENTS = 10
ANTENNA_BASES_M = ((-0.30, 0.304, 0.2535), (0.30, 0.304, 0.2591), (0.305, -0.264, 0.2515))
"""Where the rods leave the body; each tip is the matching keypoint 8, 9, 10."""
BOUNDING_CENTER_M = (0.0, 0.0, 0.16)
BOUNDING_RADIUS_M = 0.85
"""A sphere around the whole spacecraft (for shadow-map framing)."""


@dataclass(frozen=True)
class TangoMesh:
    """Triangle list of the spacecraft, ``V = 3 × triangles`` vertices.

    Attributes:
        axis: ``(V, 3)`` float32, body frame m (position, or rod-axis point).
        radial: ``(V, 3)`` float32 unit radial direction (rods) or zeros.
        radius: ``(V,)`` float32 rod radius m, 0 for non-rod vertices.
        normal: ``(V, 3)`` float32 outward unit normal, body frame.
        material: ``(V,)`` float32 :class:`Material` id.
    """

    axis: np.ndarray
    radial: np.ndarray
    radius: np.ndarray
    normal: np.ndarray
    material: np.ndarray

    @property
    def positions(self) -> np.ndarray:
        """``(V, 3)`` physical vertex positions, body frame m (rod apexes exactly at the tips)."""
        return self.axis + self.radial * self.radius[:, None]

    def interleaved(self) -> np.ndarray:
        """``(V, 11)`` float32 rows ``axis, radial, radius, normal, material`` for the VBO."""
        cols = (self.axis, self.radial, self.radius[:, None], self.normal, self.material[:, None])
        return np.concatenate(cols, axis=1).astype(np.float32)


@dataclass
class _Builder:
    rows: list[np.ndarray]

    def _append(self, axis, radial, radius, normal, material: Material) -> None:
        """One triangle, turned counter-clockwise about its normal (seen from outside).

        The winding is decided on the rod as the renderer may widen it (radius + 1 mm),
        so that triangles that are degenerate at the physical radius are oriented too.
        """
        mat = np.full((3, 1), float(material))
        cols = (axis, radial, np.asarray(radius, np.float64)[:, None], normal, mat)
        row = np.concatenate([np.asarray(c, np.float64) for c in cols], axis=1)  # (3, 11)
        p = row[:, 0:3] + row[:, 3:6] * (row[:, 6:7] + 1e-3 * np.any(row[:, 3:6], axis=1)[:, None])
        if np.dot(np.cross(p[1] - p[0], p[2] - p[0]), row[:, 7:10].sum(axis=0)) < 0:
            row = row[[0, 2, 1]]
        self.rows.append(row)

    def quad(self, corners, normal, material: Material) -> None:
        """A planar quad ``(4, 3)`` in order around its edge, as two triangles."""
        c = np.asarray(corners, np.float64)
        n = np.tile(np.asarray(normal, np.float64), (3, 1))
        for tri in ((0, 1, 2), (0, 2, 3)):
            self._append(c[list(tri)], np.zeros((3, 3)), np.zeros(3), n, material)

    def box(self, lo, hi, material: Material, top_material: Material | None = None) -> None:
        """An axis-aligned box with outward normals; ``top_material`` for its +z face."""
        x0, y0, z0 = lo
        x1, y1, z1 = hi
        faces = (
            (((x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)), (0, 0, 1)),
            (((x0, y0, z0), (x0, y1, z0), (x1, y1, z0), (x1, y0, z0)), (0, 0, -1)),
            (((x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)), (0, -1, 0)),
            (((x0, y1, z0), (x0, y1, z1), (x1, y1, z1), (x1, y1, z0)), (0, 1, 0)),
            (((x0, y0, z0), (x0, y0, z1), (x0, y1, z1), (x0, y1, z0)), (-1, 0, 0)),
            (((x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)), (1, 0, 0)),
        )
        for i, (corners, normal) in enumerate(faces):
            top = i == 0 and top_material is not None
            self.quad(corners, normal, top_material if top else material)

    def rod(self, base, tip, radius: float, cone: float, segments: int) -> None:
        """A metal cylinder from ``base`` ending in a cone whose apex is exactly ``tip``."""
        base, tip = np.asarray(base, np.float64), np.asarray(tip, np.float64)
        d = (tip - base) / np.linalg.norm(tip - base)
        e1 = np.cross(d, (0.0, 0.0, 1.0) if abs(d[2]) < 0.9 else (1.0, 0.0, 0.0))
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(d, e1)
        neck = tip - cone * d
        ang = np.linspace(0.0, 2 * math.pi, segments + 1)
        ring = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2  # (S+1, 3)
        cone_n = ring * cone + d * radius
        cone_n /= np.linalg.norm(cone_n, axis=1, keepdims=True)
        r3, m, z3 = np.full(3, radius), Material.METAL, np.zeros(3)
        for k in range(segments):
            r0, r1 = ring[k], ring[k + 1]
            side = np.array((r0, r0, r1))
            self._append(np.array((base, neck, neck)), side, r3, side, m)
            side = np.array((r0, r1, r1))
            self._append(np.array((base, neck, base)), side, r3, side, m)
            # cone: the apex ring has radius 0 (all at the tip) unless the renderer widens it
            n0, n1 = cone_n[k], cone_n[k + 1]
            ax, radial = np.array((neck, neck, tip)), np.array((r0, r1, r1))
            self._append(ax, radial, (radius, radius, 0.0), (n0, n1, n1), m)
            ax, radial = np.array((neck, tip, tip)), np.array((r0, r1, r0))
            self._append(ax, radial, (radius, 0.0, 0.0), (n0, n1, n0), m)
            # end cap around the exact tip vertex (degenerate unless widened)
            cap = np.tile(d, (3, 1))
            self._append(np.array((tip, tip, tip)), np.array((z3, r0, r1)), z3, cap, m)


def build_tango_mesh() -> TangoMesh:
    """The procedural Tango (see the module docstring); deterministic, about 400 triangles."""
    b = _Builder([])
    b.box(BODY_LO, BODY_HI, Material.MLI)
    b.box(PANEL_LO, PANEL_HI, Material.PANEL, top_material=Material.SOLAR)
    b.box((-0.12, -0.30, 0.05), (0.02, -0.264, 0.15), Material.METAL)  # star tracker block
    b.box((-0.08, -0.325, 0.07), (-0.02, -0.30, 0.13), Material.DARK)  # its baffle opening
    b.box((0.20, -0.10, -0.04), (0.30, 0.10, 0.0), Material.MLI)  # thruster block (bottom)
    for base, tip in zip(ANTENNA_BASES_M, TANGO_KEYPOINTS_M[8:11], strict=True):
        b.rod(base, tip, ANTENNA_RADIUS_M, ANTENNA_CONE_M, ANTENNA_SEGMENTS)
    data = np.concatenate(b.rows, axis=0).astype(np.float32)  # (V, 11)
    return TangoMesh(
        axis=data[:, 0:3],
        radial=data[:, 3:6],
        radius=data[:, 6],
        normal=data[:, 7:10],
        material=data[:, 10],
    )
