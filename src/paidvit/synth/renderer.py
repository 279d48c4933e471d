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

import os
import time
from collections import defaultdict
from typing import NamedTuple

import numpy as np

from ..constants import SPEEDPLUS_IMAGE_SIZE
from ..errors import UserError
from .camera import CameraModel, speedplus_camera
from .domains import DOMAIN_NAMES, Lighting, SensorEffects, sample_domain
from .gl_scene import gl_scene
from .sensor import apply_sensor

MASK_THRESHOLD = 64
"""A pixel is in the mask when its bilinear spacecraft coverage reaches 64/255 *(choice)*:
a little conservative, so sharp corners and far antenna tips stay within ~1.5 px of the
mask (at 128 the worst keypoint measured 1.9 px off, at 64 1.5 px; the area grows 1.4 %)."""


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
        self._scene = gl_scene(self.camera)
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
        pixels = self._scene.draw(R, np.asarray(t_cam_obj, np.float64), lighting)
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
