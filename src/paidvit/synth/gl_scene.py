"""The OpenGL side of the renderer: one EGL context per process and the scene drawn in it.

:class:`GLScene` holds, for one render camera, the compiled programs, the spacecraft mesh,
the textures and the framebuffers, and :meth:`GLScene.draw` renders one undistorted
pinhole frame into an RGBA8 buffer (channel meanings in :mod:`.shaders`). Passes:

1. the key light's shadow map (orthographic, framed on the spacecraft's bounding sphere,
   its resolution matched to the spacecraft's apparent size, 256–2048 texels);
2. the Earth, when present, at 1/:data:`EARTH_DOWNSCALE` resolution (it is smooth at
   pixel scale), enlarged bilinearly into the frame;
3. the spacecraft, with back faces culled, depth-tested, shaded with the shadow map, in
   the image's material set (:mod:`.materials`), reflecting its environment.
"""

from __future__ import annotations

import importlib
import importlib.util
import logging
import math
from functools import lru_cache
from typing import Any

import numpy as np

from ..errors import UserError
from . import shaders
from .camera import CameraModel, distortion_remap, gl_projection
from .domains import Lighting
from .gl_spacecraft import TEXTURE_UNITS, SpacecraftProgram, gl_matrix
from .materials import MaterialSet
from .tango import BOUNDING_CENTER_M, BOUNDING_RADIUS_M, build_tango_mesh
from .textures import crinkle_slopes, earth_albedo, wrinkle_slopes

log = logging.getLogger(__name__)

Box = tuple[int, int, int, int]
"""``(x0, y0, x1, y1)`` pixel rectangle, end exclusive."""

NEAR_M, FAR_M = 0.05, 100.0
MIN_ROD_RADIUS_PX = 1.0
"""Antenna rods are drawn at least this many output pixels in radius *(choice)*."""
EARTH_DOWNSCALE = 2
EARTH_SUN_SCALE = 0.6
"""The Earth is exposed at 0.6× the key light so that its clouds rarely saturate *(choice)*."""
SHADOW_MAP_PX = (256, 2048)
"""Smallest and largest shadow map; in between, the spacecraft's apparent diameter."""
EGL_HELP = (
    "headless OpenGL is not available: moderngl could not create an EGL context ({err}). "
    "Install an EGL driver, e.g. `apt-get install libegl1 libgl1-mesa-dri` (Mesa, CPU "
    "rendering with llvmpipe) or your GPU vendor's EGL (libnvidia-gl)"
)


def _import_triton_first() -> None:
    """Import triton (if installed) before any EGL context exists.

    With Mesa's EGL, importing triton *after* a context was created segfaults the
    process, and ``import timm`` (torchvision → torch._dynamo) imports triton lazily. Doing
    it here makes rendering and training safe in one process in either order.
    """
    if importlib.util.find_spec("triton") is not None:
        importlib.import_module("triton")


def create_gl_context() -> Any:
    """A new standalone EGL context (OpenGL ≥ 3.3); UserError naming what to install if none."""
    import moderngl

    _import_triton_first()

    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # moderngl/glcontext raise plain Exception subclasses
        first_line = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise UserError(EGL_HELP.format(err=first_line)) from None
    log.debug("GL context: %s, %s", ctx.info["GL_RENDERER"], ctx.info["GL_VERSION"])
    return ctx


@lru_cache(maxsize=1)
def gl_context() -> Any:
    """The process's one GL context, created on first use and then reused."""
    return create_gl_context()


def light_matrix(R_cam_obj: np.ndarray, t_cam_obj: np.ndarray, key_dir: np.ndarray) -> np.ndarray:
    """``(4, 4)`` camera frame → orthographic clip space of the key light's shadow map.

    The box is the spacecraft's bounding sphere; depth grows along the light's travel.
    """
    w = -np.asarray(key_dir, np.float64)
    e1 = np.cross(w, (1.0, 0.0, 0.0) if abs(w[0]) < 0.9 else (0.0, 1.0, 0.0))
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(w, e1)
    centre = R_cam_obj @ np.asarray(BOUNDING_CENTER_M) + t_cam_obj
    rows = np.stack((e1, e2, w)) / BOUNDING_RADIUS_M  # (3, 3)
    M = np.eye(4)
    M[:3, :3] = rows
    M[:3, 3] = -rows @ centre
    return M


def shadow_map_size(depth_m: float, focal_px: float) -> int:
    """Shadow-map side: the power of two ≥ the spacecraft's apparent diameter, clamped."""
    diameter_px = 2 * BOUNDING_RADIUS_M * focal_px / max(depth_m, 1e-3)
    side = 2 ** math.ceil(math.log2(max(diameter_px, 1.0)))
    return int(min(max(side, SHADOW_MAP_PX[0]), SHADOW_MAP_PX[1]))


class GLScene:
    """GL objects for one render camera: programs, mesh, textures, framebuffers."""

    def __init__(self, camera: CameraModel) -> None:
        import moderngl

        self.ctx = ctx = gl_context()
        self.remap = distortion_remap(camera)
        self.focal_px = 0.5 * (camera.K[0, 0] + camera.K[1, 1])
        w, h = self.remap.render_size
        vbo = ctx.buffer(build_tango_mesh().interleaved().tobytes())
        names = ("in_axis", "in_radial", "in_radius", "in_normal", "in_material")
        projection = gl_projection(self.remap.K_render, (w, h), NEAR_M, FAR_M)
        self.spacecraft = {  # by MaterialSet.is_mockup
            mockup: SpacecraftProgram(
                ctx, vbo, mockup, projection, MIN_ROD_RADIUS_PX / self.focal_px
            )
            for mockup in (False, True)
        }
        self.shadow_prog = ctx.program(shaders.SHADOW_VERTEX, shaders.SHADOW_FRAGMENT)
        self.shadow_vao = ctx.vertex_array(self.shadow_prog, [(vbo, "3f 3f 1f 16x", *names[:3])])
        self.earth_prog = ctx.program(shaders.FULLSCREEN_VERTEX, shaders.EARTH_FRAGMENT)
        self.earth_vao = ctx.vertex_array(self.earth_prog, [])
        self.upsample_prog = ctx.program(shaders.FULLSCREEN_VERTEX, shaders.UPSAMPLE_FRAGMENT)
        self.upsample_vao = ctx.vertex_array(self.upsample_prog, [])
        self._shadow_fbos: dict[int, tuple[Any, Any]] = {}
        self.earth_tex = self._texture(earth_albedo(), 1)
        self.wrinkle_tex = self._texture(wrinkle_slopes(), 2)
        self.crinkle_tex = self._texture(crinkle_slopes(), 2)
        small = (math.ceil(w / EARTH_DOWNSCALE), math.ceil(h / EARTH_DOWNSCALE))
        self.background_tex = ctx.texture(small, 2)
        self.background_tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.background_fbo = ctx.framebuffer(color_attachments=[self.background_tex])
        self.fbo = ctx.simple_framebuffer((w, h), components=4)
        self.pixels = np.zeros((h, w, 4), np.uint8)
        self._dirty: Box = (0, 0, w, h)
        """The part of ``pixels`` that may be non-zero."""
        self._set_static_uniforms(w, h, small)

    def _texture(self, data: np.ndarray, components: int) -> Any:
        import moderngl

        tex = self.ctx.texture(data.shape[1::-1], components, np.ascontiguousarray(data).tobytes())
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        return tex

    def _shadow_target(self, side: int) -> tuple[Any, Any]:
        """The (depth texture, framebuffer) of a shadow map of ``side`` texels (cached)."""
        import moderngl

        if side not in self._shadow_fbos:
            tex = self.ctx.depth_texture((side, side))
            tex.compare_func = "<="
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
            self._shadow_fbos[side] = (tex, self.ctx.framebuffer(depth_attachment=tex))
        return self._shadow_fbos[side]

    def _set_static_uniforms(self, w: int, h: int, small: tuple[int, int]) -> None:
        K = self.remap.K_render
        self.earth_prog["u_K"].value = (K[0, 0], K[1, 1], K[0, 2], K[1, 2])
        self.earth_prog["u_downscale"].value = float(EARTH_DOWNSCALE)
        self.earth_prog["u_albedo"].value = 2
        self.upsample_prog["u_source"].value = 3
        extent = (small[0] * EARTH_DOWNSCALE, small[1] * EARTH_DOWNSCALE)
        self.upsample_prog["u_size"].value = tuple(float(x) for x in extent)

    def draw(
        self,
        R: np.ndarray,
        t: np.ndarray,
        light: Lighting,
        materials: MaterialSet,
        roi: Box | None = None,
    ) -> np.ndarray:
        """Render one pinhole frame; returns the shared ``(H_r, W_r, 4)`` uint8 buffer.

        With ``roi = (x0, y0, x1, y1)`` (render pixels, end exclusive; only without the
        Earth) only that rectangle is cleared, drawn and read back, and the buffer is zero
        elsewhere: the same frame when nothing is visible outside it, at a cost that
        follows the spacecraft's size instead of the image's.
        """
        import moderngl

        if roi is not None and light.earth is not None:
            raise ValueError("a region of interest needs a black background (no Earth)")
        ctx = self.ctx
        L = light_matrix(R, t, light.key_dir)
        spacecraft = self.spacecraft[materials.is_mockup]
        spacecraft.set_pose(R, t)
        self.shadow_prog["u_R"].write(gl_matrix(R))
        self.shadow_prog["u_t"].value = tuple(t)
        ctx.disable(moderngl.CULL_FACE)
        shadow_tex, shadow_fbo = self._shadow_target(shadow_map_size(t[2], self.focal_px))
        if light.shadows:
            ctx.enable(moderngl.DEPTH_TEST)
            self.shadow_prog["u_light"].write(gl_matrix(L))
            shadow_fbo.use()
            shadow_fbo.clear(depth=1.0)
            ctx.polygon_offset = (2.0, 4.0)
            self.shadow_vao.render(moderngl.TRIANGLES)
            ctx.polygon_offset = (0.0, 0.0)
        self.fbo.use()
        viewport = None if roi is None else (roi[0], roi[1], roi[2] - roi[0], roi[3] - roi[1])
        self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0, viewport=viewport)
        if light.earth is not None:
            self._draw_earth(light)
        spacecraft.set_lighting(R, t, L, light)
        spacecraft.set_materials(materials)
        self.wrinkle_tex.use(TEXTURE_UNITS["u_wrinkle_tex"])
        shadow_tex.use(TEXTURE_UNITS["u_shadow_map"])
        self.crinkle_tex.use(TEXTURE_UNITS["u_crinkle_tex"])
        ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        ctx.front_face = "cw"  # the projection mirrors y (see gl_projection)
        ctx.scissor = viewport
        spacecraft.vao.render(moderngl.TRIANGLES)
        ctx.scissor = None
        self._read(roi)
        return self.pixels

    def _read(self, roi: Box | None) -> None:
        """Read the frame (or ``roi`` of it, zeroing what an earlier frame left outside)."""
        if roi is None:
            self.fbo.read_into(self.pixels, components=4)
            self._dirty = (0, 0, *self.remap.render_size)
            return
        x0, y0, x1, y1 = self._dirty
        self.pixels[y0:y1, x0:x1] = 0
        x0, y0, x1, y1 = self._dirty = roi
        if x1 > x0 and y1 > y0:
            block = np.empty((y1 - y0, x1 - x0, 4), np.uint8)
            self.fbo.read_into(block, viewport=(x0, y0, x1 - x0, y1 - y0), components=4)
            self.pixels[y0:y1, x0:x1] = block

    def _draw_earth(self, light: Lighting) -> None:
        import moderngl

        p = self.earth_prog
        p["u_centre"].value = tuple(light.earth.centre)
        p["u_earth_rot"].write(gl_matrix(light.earth.rotation))
        p["u_sun_dir"].value = tuple(light.key_dir)
        p["u_sun"].value = EARTH_SUN_SCALE * light.key_intensity
        self.ctx.disable(moderngl.DEPTH_TEST)
        self.earth_tex.use(2)
        self.background_fbo.use()
        self.earth_vao.render(moderngl.TRIANGLES, vertices=3)
        self.fbo.use()
        self.background_tex.use(3)
        self.upsample_vao.render(moderngl.TRIANGLES, vertices=3)


@lru_cache(maxsize=4)
def _scene_cached(key: tuple[float, ...]) -> GLScene:
    width, height = int(key[0]), int(key[1])
    K = np.array(key[2:11], dtype=np.float64).reshape(3, 3)
    return GLScene(CameraModel(width, height, K, np.array(key[11:16], dtype=np.float64)))


def gl_scene(camera: CameraModel) -> GLScene:
    """The process's scene for ``camera`` (built once, shared by every renderer)."""
    return _scene_cached(camera.key())
