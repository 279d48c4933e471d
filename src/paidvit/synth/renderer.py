"""The in-process renderer: one headless OpenGL (EGL) context per process, reused.

:class:`TangoRenderer` draws the procedural Tango (:mod:`.tango`) in one domain's
materials and lighting (:mod:`.domains`, :mod:`.materials`) as an undistorted pinhole
image slightly wider than the output, applies the SPEED+ lens distortion exactly with
``cv2.remap`` (:mod:`.camera`) and then the domain's lens (:mod:`.optics`) and sensor
(:mod:`.sensor`) effects. Creating a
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
import torch

from .. import geometry
from ..constants import SPEEDPLUS_IMAGE_SIZE
from ..errors import UserError
from .camera import CameraModel, speedplus_camera
from .domains import DOMAIN_NAMES, DomainSample, sample_domain
from .gl_scene import Box, gl_scene
from .optics import FrameOptics, apply_optics, grow
from .sensor import apply_sensor
from .tango import build_tango_mesh

ROI_MARGIN_PX = 6
"""Margin of :meth:`TangoRenderer.spacecraft_roi` around the projected vertices: widened
rods (≤ 1 px), bilinear footprint (1 px) and the bulge of distorted edges, with slack."""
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
        sample: the lighting, materials, optics and sensor parameters used.
    """

    image: np.ndarray
    mask: np.ndarray
    unlit: np.ndarray
    sample: DomainSample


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
        self._vertices = np.unique(build_tango_mesh().positions.astype(np.float64), axis=0)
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
        sample = sample_domain(self.domain, rng)
        return self.render_with(R_cam_obj, t_cam_obj, sample, rng)

    def render_with(
        self,
        R_cam_obj: np.ndarray,
        t_cam_obj: np.ndarray,
        sample: DomainSample,
        rng: np.random.Generator,
    ) -> Rendered:
        """Render with explicit scene, optics and sensor parameters (``rng``: noise)."""
        import cv2

        t0 = time.perf_counter()
        R, t = np.asarray(R_cam_obj, np.float64), np.asarray(t_cam_obj, np.float64)
        lighting = sample.lighting
        roi = render_roi = None
        if lighting.earth is None:  # black background: work only around the spacecraft
            roi, render_roi = self.spacecraft_roi(R, t), self.spacecraft_render_roi(R, t)
        pixels = self._scene.draw(R, t, lighting, sample.materials, render_roi)
        t1 = time.perf_counter()
        radiance, overexposed, coverage, unlit = cv2.split(self.distort(pixels, roi))
        t2 = time.perf_counter()
        _, mask = cv2.threshold(coverage, MASK_THRESHOLD - 1, 255, cv2.THRESH_BINARY)
        frame = FrameOptics(self.camera.K, self.camera.size, float(t[2]), lighting.key_dir, roi)
        image = apply_optics(radiance, overexposed, sample.optics, frame)
        image = apply_sensor(image, overexposed, sample.sensor, rng, _target_region(mask))
        t3 = time.perf_counter()
        self.timings["render"] += t1 - t0
        self.timings["remap"] += t2 - t1
        self.timings["post"] += t3 - t2
        return Rendered(image, mask, unlit, sample)

    def spacecraft_roi(self, R_cam_obj: np.ndarray, t_cam_obj: np.ndarray) -> tuple[slice, slice]:
        """Output rows and columns that can see the spacecraft (its vertices' box + margin).

        On a black background every other output pixel samples only zeros, so remapping
        this region alone gives exactly the same image.
        """
        uv = self.camera.project(self._vertices @ R_cam_obj.T + t_cam_obj)  # (V, 2)
        lo = np.floor(uv.min(axis=0)).astype(int) - ROI_MARGIN_PX
        hi = np.ceil(uv.max(axis=0)).astype(int) + ROI_MARGIN_PX + 1
        x0, y0 = np.maximum(lo, 0)
        x1, y1 = np.minimum(hi, self.camera.size)
        return slice(min(y0, y1), y1), slice(min(x0, x1), x1)

    def spacecraft_render_roi(self, R_cam_obj: np.ndarray, t_cam_obj: np.ndarray) -> Box:
        """The pinhole-render rectangle ``(x0, y0, x1, y1)`` that holds the spacecraft."""
        x_cam = torch.from_numpy(self._vertices @ R_cam_obj.T + t_cam_obj)
        K_render = torch.from_numpy(self._scene.remap.K_render)
        uv = geometry.project_points(x_cam, K_render, None).numpy()  # pinhole: no distortion
        lo = np.floor(uv.min(axis=0)).astype(int) - ROI_MARGIN_PX
        hi = np.ceil(uv.max(axis=0)).astype(int) + ROI_MARGIN_PX + 1
        (x0, y0), (x1, y1) = np.maximum(lo, 0), np.minimum(hi, self._scene.remap.render_size)
        return int(min(x0, x1)), int(min(y0, y1)), int(x1), int(y1)

    def distort(self, pixels: np.ndarray, roi: tuple[slice, slice] | None = None) -> np.ndarray:
        """Remap the pinhole frame ``(H_r, W_r, C)`` to the distorted image ``(H, W, C)``.

        With ``roi`` only those output pixels are resampled and the rest are 0.
        """
        import cv2

        m = self._scene.remap
        if roi is None:
            return cv2.remap(
                pixels, m.map1, m.map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
            )
        out = np.zeros((self.camera.height, self.camera.width, pixels.shape[2]), np.uint8)
        if out[roi].size:
            out[roi] = cv2.remap(pixels, m.map1[roi], m.map2[roi], cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_CONSTANT)  # fmt: skip
        return out


TARGET_MARGIN_PX = 8
"""The target's signal region: its mask's box widened by this (defocus, bilinear spread)."""


def _target_region(mask: np.ndarray) -> tuple[slice, slice]:
    """Rows and columns of the mask's bounding box plus :data:`TARGET_MARGIN_PX`."""
    import cv2

    x, y, w, h = cv2.boundingRect(mask)
    box = (slice(y, y + h), slice(x, x + w))
    return grow(box, (TARGET_MARGIN_PX, TARGET_MARGIN_PX), mask.shape)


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
