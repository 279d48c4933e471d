"""The spacecraft's GL program for one material family, and its per-draw uniforms.

:class:`SpacecraftProgram` wraps the compiled program (CAD or mock-up variant of
:func:`~paidvit.synth.shaders.spacecraft_fragment`) and its vertex array, and sets what
one draw needs: the pose, the lights, the beam, the environment (mock-up only) and the
material set (skipped when it is the set of the previous draw).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import shaders
from .domains import Environment, Lighting
from .materials import RADIATOR_BOX_M, CellPattern, MaterialSet
from .tango import BOUNDING_CENTER_M, Material

TEXTURE_UNITS = {"u_wrinkle_tex": 0, "u_shadow_map": 1, "u_crinkle_tex": 4}
"""Texture units of the spacecraft's samplers (:class:`~paidvit.synth.gl_scene.GLScene`
binds the textures to them)."""


def gl_matrix(M: np.ndarray) -> bytes:
    """A matrix as GLSL's column-major float32 bytes."""
    return np.ascontiguousarray(M.T, dtype=np.float32).tobytes()


def _pattern(cells: CellPattern) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The two shader vectors of a tile pattern: (pitch, gaps), (gap look, jitter)."""
    pitch_gap = (*cells.cell_m, *cells.gap)
    return pitch_gap, (cells.gap_albedo, cells.gap_specular, cells.shade_jitter)


class SpacecraftProgram:
    """The spacecraft program of one material family (``mockup`` or CAD) on a mesh VBO.

    Args:
        ctx: the GL context. vbo: the interleaved mesh (:meth:`TangoMesh.interleaved`).
        mockup: compile the mock-up variant. projection: ``(4, 4)`` camera → clip.
        min_radius_per_m: the rods' minimum radius per metre of depth.
    """

    def __init__(
        self, ctx: Any, vbo: Any, mockup: bool, projection: np.ndarray, min_radius_per_m: float
    ) -> None:
        names = ("in_axis", "in_radial", "in_radius", "in_normal", "in_material")
        self.mockup = mockup
        self.prog = p = ctx.program(shaders.SPACECRAFT_VERTEX, shaders.spacecraft_fragment(mockup))
        self.vao = ctx.vertex_array(p, [(vbo, "3f 3f 1f 3f 1f", *names)])
        self._materials: MaterialSet | None = None
        for name, unit in TEXTURE_UNITS.items():
            if name in p:
                p[name].value = unit
        p["u_proj"].write(gl_matrix(projection))
        p["u_min_radius_per_m"].value = min_radius_per_m

    def set_pose(self, R: np.ndarray, t: np.ndarray) -> None:
        self.prog["u_R"].write(gl_matrix(R))
        self.prog["u_t"].value = tuple(t)

    def set_lighting(self, R: np.ndarray, t: np.ndarray, L: np.ndarray, light: Lighting) -> None:
        """The lights (``L``: camera → key light's shadow-map clip space), beam, environment."""
        p = self.prog
        p["u_light"].write(gl_matrix(L))
        p["u_shadows"].value = bool(light.shadows)
        p["u_key_dir"].value = tuple(light.key_dir)
        p["u_key"].value = light.key_intensity
        p["u_fill_dir"].write(np.asarray(light.fill_dirs, np.float32).tobytes())
        p["u_fill"].value = list(light.fill_intensity)
        p["u_n_fill"].value = int(np.count_nonzero(light.fill_intensity))
        p["u_ambient"].value = light.ambient
        p["u_spec_gain"].value = light.specular_gain
        p["u_shininess_scale"].value = light.shininess_scale
        beam = light.beam
        if beam is None:
            p["u_beam"].value = (0.0, 0.0, 0.0)
        else:
            p["u_beam_centre"].value = tuple(R @ np.asarray(BOUNDING_CENTER_M) + t + beam.offset_m)
            p["u_beam"].value = (beam.radius_m, beam.edge_m, beam.falloff)
        if self.mockup:
            self._set_environment(light.environment)

    def _set_environment(self, env: Environment | None) -> None:
        p = self.prog
        if env is None:
            p["u_n_env"].value = 0
            p["u_room"].value = (0.0, 0.0)
            return
        n = len(env.lobe_radiance)
        outer = np.cos(np.deg2rad(env.lobe_radius_deg + env.lobe_edge_deg))
        inner = np.cos(np.deg2rad(np.maximum(env.lobe_radius_deg - env.lobe_edge_deg, 0.0)))
        columns = (env.lobe_dirs, np.stack((outer, inner), axis=1), env.lobe_radiance)
        for name, values in zip(("u_env_dir", "u_env_cos", "u_env_radiance"), columns, strict=True):
            padded = np.zeros((shaders.N_ENV, *np.shape(values)[1:]), np.float32)
            padded[:n] = values
            p[name].write(padded.tobytes())
        p["u_n_env"].value = n
        p["u_env_key_lobe"].value = bool(env.key_lobe)
        p["u_room_dir"].value = tuple(env.room_dir)
        p["u_room"].value = tuple(env.room_radiance)

    def set_materials(self, materials: MaterialSet) -> None:
        if materials is self._materials:
            return
        p = self.prog
        mats = [materials.params[m] for m in Material]
        for name, field in (("u_albedo", "albedo"), ("u_spec", "specular"),
                            ("u_shininess", "shininess"), ("u_wrinkle", "wrinkle")):  # fmt: skip
            p[name].value = [getattr(m, field) for m in mats]
        if self.mockup:
            p["u_mirror"].value = [m.mirror for m in mats]
            p["u_crinkle"].value = materials.crinkle
            p["u_crinkle_period"].value = materials.crinkle_period_m
            p["u_anisotropy"].value = materials.anisotropy
            p["u_cells"].value, p["u_cells_look"].value = _pattern(materials.cells)
            (y0, z0), (y1, z1) = RADIATOR_BOX_M if materials.radiator else ((1, 1), (0, 0))
            p["u_rad_box"].value = (y0, z0, y1, z1)  # an empty box: no radiators
            if materials.radiator is not None:
                rad, pattern = materials.radiator
                p["u_rad"].value = (rad.albedo, rad.specular, rad.shininess, rad.mirror)
                p["u_rad_cells"].value, p["u_rad_look"].value = _pattern(pattern)
        self._materials = materials
