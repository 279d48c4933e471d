"""The in-process renderer: one headless OpenGL (EGL) context per process, reused.

:class:`TangoRenderer` draws the procedural Tango (:mod:`.tango`) under one domain's
lighting (:mod:`.domains`) as an undistorted pinhole image slightly wider than the
output, applies the SPEED+ lens distortion exactly with ``cv2.remap``
(:mod:`.camera`) and then the domain's sensor effects (:mod:`.sensor`). Creating a
renderer is cheap after the first one in a process: the GL context, the compiled
programs, the mesh, the textures and the framebuffers are shared by every renderer of
the same camera.
"""

from __future__ import annotations

import logging
import os
import time
from collections import defaultdict
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from ..constants import SPEEDPLUS_IMAGE_SIZE
from ..errors import UserError
from . import shaders
from .camera import CameraModel, DistortionRemap, distortion_remap, gl_projection, speedplus_camera
from .domains import DOMAIN_NAMES, Lighting, SensorEffects, sample_domain
from .sensor import apply_sensor
from .tango import BOUNDING_CENTER_M, BOUNDING_RADIUS_M, MATERIALS, build_tango_mesh
from .textures import earth_albedo, wrinkle_slopes

log = logging.getLogger(__name__)

NEAR_M, FAR_M = 0.05, 100.0
MIN_ROD_RADIUS_PX = 1.0
"""Antenna rods are drawn at least this many output pixels in radius *(choice)*."""
MASK_THRESHOLD = 64
"""A pixel is in the mask when its bilinear spacecraft coverage reaches 64/255 *(choice)*:
a little conservative, so sharp corners and far antenna tips stay within ~1.5 px of the
mask (at 128 the worst keypoint measured 1.9 px off, at 64 1.5 px; the area grows 1.4 %)."""
EGL_HELP = (
    "headless OpenGL is not available: moderngl could not create an EGL context ({err}). "
    "Install an EGL driver, e.g. `apt-get install libegl1 libgl1-mesa-dri` (Mesa, CPU "
    "rendering with llvmpipe) or your GPU vendor's EGL (libnvidia-gl)"
)


class Rendered(NamedTuple):
    """One rendered image and what went into it.

    Attributes:
        image: ``(H, W)`` uint8 grayscale as the sensor records it.
        mask: ``(H, W)`` uint8, 255 on the spacecraft.
        unlit: ``(H, W)`` uint8, ≥ 128 on spacecraft points no light reaches directly.
        lighting, sensor: the scene and sensor parameters used.
    """

    image: np.ndarray
    mask: np.ndarray
    unlit: np.ndarray
    lighting: Lighting
    sensor: SensorEffects


def create_gl_context() -> Any:
    """A new standalone EGL context (OpenGL ≥ 3.3); UserError naming what to install if none."""
    import moderngl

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


def _shadow_map_size(remap: DistortionRemap) -> int:
    return int(min(2048, 2 ** np.ceil(np.log2(max(remap.render_size)))))


class _Scene:
    """GL objects for one render camera: programs, mesh, textures, framebuffers."""

    def __init__(self, camera: CameraModel) -> None:
        import moderngl

        ctx = gl_context()
        self.ctx = ctx
        self.remap = distortion_remap(camera)
        w, h = self.remap.render_size
        mesh = build_tango_mesh()
        vbo = ctx.buffer(mesh.interleaved().tobytes())
        fmt = "3f 3f 1f 3f 1f"
        names = ("in_axis", "in_radial", "in_radius", "in_normal", "in_material")
        self.prog = ctx.program(shaders.SPACECRAFT_VERTEX, shaders.SPACECRAFT_FRAGMENT)
        self.vao = ctx.vertex_array(self.prog, [(vbo, fmt, *names)])
        self.shadow_prog = ctx.program(shaders.SHADOW_VERTEX, shaders.SHADOW_FRAGMENT)
        self.shadow_vao = ctx.vertex_array(self.shadow_prog, [(vbo, "3f 3f 1f 16x", *names[:3])])
        self.earth_prog = ctx.program(shaders.FULLSCREEN_VERTEX, shaders.EARTH_FRAGMENT)
        self.earth_vao = ctx.vertex_array(self.earth_prog, [])
        s = _shadow_map_size(self.remap)
        self.shadow_tex = ctx.depth_texture((s, s))
        self.shadow_tex.compare_func = "<="
        self.shadow_tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.shadow_fbo = ctx.framebuffer(depth_attachment=self.shadow_tex)
        albedo = earth_albedo()
        self.earth_tex = ctx.texture(albedo.shape[::-1], 1, albedo.tobytes())
        self.earth_tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        wrinkles = wrinkle_slopes()
        self.wrinkle_tex = ctx.texture(wrinkles.shape[1::-1], 2, wrinkles.tobytes())
        self.wrinkle_tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.fbo = ctx.simple_framebuffer((w, h), components=4)
        self.pixels = np.empty((h, w, 4), np.uint8)
        self.proj = gl_projection(self.remap.K_render, (w, h), NEAR_M, FAR_M)
        self._set_static_uniforms(camera)

    def _set_static_uniforms(self, camera: CameraModel) -> None:
        mats = [MATERIALS[m] for m in sorted(MATERIALS)]
        self.prog["u_albedo"].value = [m.albedo for m in mats]
        self.prog["u_spec"].value = [m.specular for m in mats]
        self.prog["u_shininess"].value = [m.shininess for m in mats]
        self.prog["u_wrinkle"].value = [m.wrinkle for m in mats]
        self.prog["u_wrinkle_tex"].value = 0
        self.prog["u_shadow_map"].value = 1
        self.prog["u_proj"].write(_mat(self.proj))
        f_mean = 0.5 * (camera.K[0, 0] + camera.K[1, 1])
        self.prog["u_min_radius_per_m"].value = MIN_ROD_RADIUS_PX / f_mean
        K = self.remap.K_render
        self.earth_prog["u_K"].value = (K[0, 0], K[1, 1], K[0, 2], K[1, 2])
        self.earth_prog["u_albedo"].value = 2


def _mat(M: np.ndarray) -> bytes:
    """A matrix as GLSL's column-major float32 bytes."""
    return np.ascontiguousarray(M.T, dtype=np.float32).tobytes()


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


@lru_cache(maxsize=4)
def _scene_cached(key: tuple[float, ...]) -> _Scene:
    width, height = int(key[0]), int(key[1])
    K = np.array(key[2:11], dtype=np.float64).reshape(3, 3)
    return _Scene(CameraModel(width, height, K, np.array(key[11:16], dtype=np.float64)))


class TangoRenderer:
    """Renders the procedural Tango for one camera and one illumination domain.

    Args:
        size: ``(width, height)``; the SPEED+ camera is scaled to it (ignored when
            ``camera`` is given). Default 1920×1200.
        camera: the camera model (K, distortion, size), e.g. from ``camera.json``.
        domain: ``synthetic``, ``lightbox`` or ``sunlamp``.

    ``timings`` accumulates seconds per stage (``render``, ``remap``, ``post``) over
    every call, for benchmarks.
    """

    def __init__(
        self,
        size: tuple[int, int] | None = None,
        camera: CameraModel | None = None,
        domain: str = "synthetic",
    ) -> None:
        if domain not in DOMAIN_NAMES:
            raise UserError(f"unknown synthetic domain {domain!r}; expected one of {DOMAIN_NAMES}")
        self.camera = camera or speedplus_camera(size or SPEEDPLUS_IMAGE_SIZE)
        self.domain = domain
        self._scene = _scene_cached(self.camera.key())
        self.timings: dict[str, float] = defaultdict(float)

    def render(
        self, R_cam_obj: np.ndarray, t_cam_obj: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """One image of the pose ``x_cam = R_cam_obj x_obj + t_cam_obj`` (m).

        Lighting and sensor effects are drawn from ``rng`` for this renderer's domain.

        Returns:
            image: ``(H, W)`` uint8 grayscale, distorted like ``camera``.
            mask: ``(H, W)`` uint8, 255 on the spacecraft, 0 elsewhere.
        """
        out = self.render_detailed(R_cam_obj, t_cam_obj, rng)
        return out.image, out.mask

    def render_detailed(
        self, R_cam_obj: np.ndarray, t_cam_obj: np.ndarray, rng: np.random.Generator
    ) -> Rendered:
        """Like :meth:`render`, also returning the unlit map and the scene parameters."""
        lighting, sensor = sample_domain(self.domain, rng)
        return self.render_with(R_cam_obj, t_cam_obj, lighting, sensor, rng)

    def render_with(
        self,
        R_cam_obj: np.ndarray,
        t_cam_obj: np.ndarray,
        lighting: Lighting,
        sensor: SensorEffects,
        rng: np.random.Generator,
    ) -> Rendered:
        """Render with explicit lighting and sensor effects (``rng``: sensor noise)."""
        import cv2

        t0 = time.perf_counter()
        R = np.asarray(R_cam_obj, np.float64)
        pixels = self._draw(R, np.asarray(t_cam_obj, np.float64), lighting)
        t1 = time.perf_counter()
        remap = self._scene.remap
        distorted = cv2.remap(
            pixels, remap.map1, remap.map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
        )
        radiance, overexposed, coverage, unlit = cv2.split(distorted)
        t2 = time.perf_counter()
        _, mask = cv2.threshold(coverage, MASK_THRESHOLD - 1, 255, cv2.THRESH_BINARY)
        image = apply_sensor(radiance, overexposed, sensor, rng)
        t3 = time.perf_counter()
        self.timings["render"] += t1 - t0
        self.timings["remap"] += t2 - t1
        self.timings["post"] += t3 - t2
        return Rendered(image, mask, unlit, lighting, sensor)

    def _draw(self, R: np.ndarray, t: np.ndarray, light: Lighting) -> np.ndarray:
        """Render the pinhole image; returns the shared ``(H_r, W_r, 4)`` uint8 buffer."""
        import moderngl

        sc, ctx = self._scene, self._scene.ctx
        L = light_matrix(R, t, light.key_dir)
        for prog in (sc.prog, sc.shadow_prog):
            prog["u_R"].write(_mat(R))
            prog["u_t"].value = tuple(t)
        ctx.enable(moderngl.DEPTH_TEST)
        if light.shadows:
            sc.shadow_prog["u_light"].write(_mat(L))
            sc.shadow_fbo.use()
            sc.shadow_fbo.clear(depth=1.0)
            ctx.polygon_offset = (2.0, 4.0)
            sc.shadow_vao.render(moderngl.TRIANGLES)
            ctx.polygon_offset = (0.0, 0.0)
        sc.fbo.use()
        sc.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        if light.earth is not None:
            self._draw_earth(light)
        self._set_lighting(L, light)
        sc.wrinkle_tex.use(0)
        sc.shadow_tex.use(1)
        sc.vao.render(moderngl.TRIANGLES)
        sc.fbo.read_into(sc.pixels, components=4)
        return sc.pixels

    def _draw_earth(self, light: Lighting) -> None:
        import moderngl

        sc = self._scene
        p = sc.earth_prog
        p["u_centre"].value = tuple(light.earth.centre)
        p["u_earth_rot"].write(_mat(light.earth.rotation))
        p["u_sun_dir"].value = tuple(light.key_dir)
        p["u_sun"].value = light.key_intensity
        sc.earth_tex.use(2)
        sc.ctx.disable(moderngl.DEPTH_TEST)
        sc.earth_vao.render(moderngl.TRIANGLES, vertices=3)
        sc.ctx.enable(moderngl.DEPTH_TEST)

    def _set_lighting(self, L: np.ndarray, light: Lighting) -> None:
        p = self._scene.prog
        p["u_light"].write(_mat(L))
        p["u_shadows"].value = bool(light.shadows)
        p["u_key_dir"].value = tuple(light.key_dir)
        p["u_key"].value = light.key_intensity
        p["u_fill_dir"].write(np.asarray(light.fill_dirs, np.float32).tobytes())
        p["u_fill"].value = list(light.fill_intensity)
        p["u_ambient"].value = light.ambient
        p["u_spec_gain"].value = light.specular_gain
        p["u_shininess_scale"].value = light.shininess_scale


def configure_worker_threads() -> None:
    """Single-threaded llvmpipe, OpenCV and torch for one of several worker processes.

    Must run before the process's GL context is created (llvmpipe reads LP_NUM_THREADS
    at context creation).
    """
    import cv2
    import torch

    os.environ["LP_NUM_THREADS"] = "1"
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
