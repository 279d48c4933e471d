"""The synthetic camera: SPEED+ intrinsics at any size, and the exact distortion remap.

The generator renders an undistorted pinhole image with OpenGL, slightly wider than the
output so that every distorted output pixel has a source, and then resamples it once
with ``cv2.remap``: each output pixel ``(u, v)`` is undistorted to its ray
``(x_n, y_n, 1)`` with :func:`paidvit.geometry.undistort_points` and projected with the
pinhole render camera. A body point therefore appears exactly where
:func:`paidvit.geometry.project_points` puts it with ``camera.json``'s K and
distortion (up to the 1/32 px resolution of OpenCV's fixed-point maps).

Scaling *(choice)*: a size other than 1920×1200 is the same lens on a sensor with
bigger or smaller pixels. ``K`` is :func:`paidvit.geometry.scale_intrinsics` of the
SPEED+ matrix with ``sx = W / 1920``, ``sy = H / 1200`` (pixel-centre convention),
the focal lengths ``fx``, ``fy`` in metres stay the physical ones, the pixel pitch
becomes ``ppx = fx / K[0, 0]``, ``ppy = fy / K[1, 1]``, and the distortion
coefficients (which act on normalised coordinates) are unchanged.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
import torch

from .. import geometry
from ..constants import (
    SPEEDPLUS_CAMERA_MATRIX,
    SPEEDPLUS_DIST_COEFFS,
    SPEEDPLUS_FOCAL_LENGTH_M,
    SPEEDPLUS_IMAGE_SIZE,
)

RENDER_MARGIN_PX = 3
"""Extra pinhole pixels around the area the remap reads (bilinear footprint and slack)."""
MAP_BLOCK_ROWS = 16


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A pinhole camera with OpenCV distortion, as in ``camera.json``.

    Attributes:
        width, height: image size in pixels.
        K: ``(3, 3)`` float64 intrinsics, pixels (pixel-centre convention, docs/conventions.md §2).
        dist: ``(5,)`` float64 OpenCV distortion ``(k1, k2, p1, p2, k3)``.
        focal_length_m: physical ``(fx, fy)`` in metres.
    """

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray
    focal_length_m: tuple[float, float] = field(default=SPEEDPLUS_FOCAL_LENGTH_M)

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return self.width, self.height

    def key(self) -> tuple[float, ...]:
        """A hashable identity (for caches keyed by camera)."""
        return (self.width, self.height, *self.K.ravel().tolist(), *self.dist.tolist())

    def to_json(self) -> dict[str, Any]:
        """The ``camera.json`` mapping with the real SPEED+ keys."""
        fx_m, fy_m = self.focal_length_m
        return {
            "Nu": self.width,
            "Nv": self.height,
            "ppx": fx_m / float(self.K[0, 0]),
            "ppy": fy_m / float(self.K[1, 1]),
            "fx": fx_m,
            "fy": fy_m,
            "ccx": float(self.K[0, 2]),
            "ccy": float(self.K[1, 2]),
            "cameraMatrix": self.K.tolist(),
            "distCoeffs": self.dist.tolist(),
        }

    def project(self, x_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points ``(..., 3)`` m → distorted pixels ``(..., 2)`` (float64)."""
        uv = geometry.project_points(
            torch.as_tensor(x_cam, dtype=torch.float64),
            torch.from_numpy(self.K),
            torch.from_numpy(self.dist),
        )
        return uv.numpy()

    def pixel_rays(self, uv: np.ndarray) -> np.ndarray:
        """Distorted pixels ``(..., 2)`` → undistorted normalised rays ``(..., 2)``."""
        xy = geometry.undistort_points(
            torch.as_tensor(uv, dtype=torch.float64),
            torch.from_numpy(self.K),
            torch.from_numpy(self.dist),
        )
        return xy.numpy()


def speedplus_camera(size: tuple[int, int] = SPEEDPLUS_IMAGE_SIZE) -> CameraModel:
    """The SPEED+ camera (conventions §3) for an image of ``size = (width, height)`` pixels."""
    width, height = size
    K = torch.tensor(SPEEDPLUS_CAMERA_MATRIX, dtype=torch.float64)
    if (width, height) != SPEEDPLUS_IMAGE_SIZE:
        sx, sy = width / SPEEDPLUS_IMAGE_SIZE[0], height / SPEEDPLUS_IMAGE_SIZE[1]
        K = geometry.scale_intrinsics(K, sx, sy)
    return CameraModel(width, height, K.numpy(), np.array(SPEEDPLUS_DIST_COEFFS, np.float64))


@dataclass(frozen=True, eq=False)
class DistortionRemap:
    """The pinhole render camera and the ``cv2.remap`` maps onto the distorted image.

    Attributes:
        render_size: ``(width, height)`` of the pinhole render, pixels.
        K_render: ``(3, 3)`` pinhole intrinsics of the render (same focal lengths).
        map1, map2: OpenCV fixed-point maps (``CV_16SC2``, ``CV_16UC1``) of shape
            ``(H, W, 2)`` and ``(H, W)``: output pixel → render pixel.
        map_xy: ``(H, W, 2)`` float32 render-pixel coordinates of each output pixel.
    """

    render_size: tuple[int, int]
    K_render: np.ndarray
    map1: np.ndarray
    map2: np.ndarray
    map_xy: np.ndarray


def _render_camera(camera: CameraModel, rays: np.ndarray) -> tuple[tuple[int, int], np.ndarray]:
    """The smallest pinhole camera (same fx, fy) whose image holds every ray ``(H, W, 2)``."""
    K = camera.K
    uv_pin = geometry.normalized_to_pixels(torch.from_numpy(rays), torch.from_numpy(K)).numpy()
    lo = uv_pin.reshape(-1, 2).min(axis=0) - RENDER_MARGIN_PX
    hi = uv_pin.reshape(-1, 2).max(axis=0) + RENDER_MARGIN_PX
    lo, hi = np.floor(lo), np.ceil(hi)
    K_render = K.copy()
    K_render[0, 2] -= lo[0]
    K_render[1, 2] -= lo[1]
    size = (int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1)
    return size, K_render


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Temporarily limit torch's intra-op threads (many small ops thrash shared cores)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def _pixel_grid_rays(camera: CameraModel) -> np.ndarray:
    """``(H, W, 2)`` undistorted rays of every pixel, in row blocks that stay in cache."""
    u = np.arange(camera.width, dtype=np.float64)
    rays = np.empty((camera.height, camera.width, 2))
    with torch_threads(1):
        for top in range(0, camera.height, MAP_BLOCK_ROWS):
            v = np.arange(top, min(top + MAP_BLOCK_ROWS, camera.height), dtype=np.float64)
            uu, vv = np.meshgrid(u, v)
            rays[top : top + len(v)] = camera.pixel_rays(np.stack((uu, vv), axis=-1))
    return rays


@lru_cache(maxsize=4)
def _distortion_remap_cached(key: tuple[float, ...]) -> DistortionRemap:
    import cv2

    width, height = int(key[0]), int(key[1])
    K = np.array(key[2:11], dtype=np.float64).reshape(3, 3)
    camera = CameraModel(width, height, K, np.array(key[11:16], dtype=np.float64))
    rays = _pixel_grid_rays(camera)  # (H, W, 2)
    size, K_render = _render_camera(camera, rays)
    map_xy = geometry.normalized_to_pixels(torch.from_numpy(rays), torch.from_numpy(K_render))
    map_xy = map_xy.numpy().astype(np.float32)  # (H, W, 2)
    map1, map2 = cv2.convertMaps(map_xy, None, cv2.CV_16SC2)
    return DistortionRemap(size, K_render, map1, map2, map_xy)


def distortion_remap(camera: CameraModel) -> DistortionRemap:
    """The render camera and remap maps of ``camera`` (computed once per camera, cached)."""
    return _distortion_remap_cached(camera.key())


def gl_projection(K: np.ndarray, size: tuple[int, int], near_m: float, far_m: float) -> np.ndarray:
    """OpenGL clip matrix ``(4, 4)`` of a pinhole camera, camera frame (OpenCV) → clip.

    Window coordinates are ``(u + 0.5, v + 0.5)`` for pixel ``(u, v)``, so the image is
    read back from the framebuffer with row 0 at the top without a flip (the y mirror
    reverses triangle winding; the renderer does not cull).
    """
    width, height = size
    a = (far_m + near_m) / (far_m - near_m)
    b = -2.0 * far_m * near_m / (far_m - near_m)
    return np.array(
        [
            [2 * K[0, 0] / width, 2 * K[0, 1] / width, 2 * (K[0, 2] + 0.5) / width - 1, 0],
            [0, 2 * K[1, 1] / height, 2 * (K[1, 2] + 0.5) / height - 1, 0],
            [0, 0, a, b],
            [0, 0, 1, 0],
        ],
        dtype=np.float64,
    )
