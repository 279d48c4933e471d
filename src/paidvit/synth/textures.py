"""Procedural textures made once per process: the Earth's albedo, MLI wrinkles and the
mock-up foil's crinkle facets.

The first two come from periodic power-law noise (white noise shaped in the Fourier
domain), the facets from a periodic jittered Voronoi tiling, so all tile seamlessly.
They use fixed seeds: the textures are part of the renderer, not of an image, and every
worker builds the same ones.
"""

from __future__ import annotations

import numpy as np

EARTH_TEXTURE_SEED = 20210501
WRINKLE_TEXTURE_SEED = 7
CRINKLE_TEXTURE_SEED = 11


def periodic_noise(shape: tuple[int, int], beta: float, rng: np.random.Generator) -> np.ndarray:
    """``shape`` float32 tileable noise with power spectrum ``∝ 1/f^beta``, zero mean, unit σ."""
    h, w = shape
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    spectrum = rng.standard_normal((h, w // 2 + 1)) + 1j * rng.standard_normal((h, w // 2 + 1))
    spectrum *= f ** (-beta / 2)
    spectrum[0, 0] = 0.0
    field = np.fft.irfft2(spectrum, s=shape)
    return ((field - field.mean()) / field.std()).astype(np.float32)


def earth_albedo(size: tuple[int, int] = (1024, 512)) -> np.ndarray:
    """``(H, W)`` uint8 equirectangular Earth albedo (×255): oceans, land, ice, clouds."""
    w, h = size
    rng = np.random.default_rng(EARTH_TEXTURE_SEED)
    continents = periodic_noise((h, w), 3.2, rng)
    relief = periodic_noise((h, w), 2.0, rng)
    clouds = periodic_noise((h, w), 2.4, rng)
    lat = np.abs(np.linspace(-90.0, 90.0, h, dtype=np.float32))[:, None]
    land = continents > 0.35
    albedo = np.where(land, 0.16 + 0.05 * relief, 0.06).astype(np.float32)
    albedo = np.where(lat > 72.0, 0.75, albedo)
    cover = np.clip((clouds - 0.1) / 1.2, 0.0, 1.0)
    albedo = albedo * (1 - cover) + 0.85 * cover
    return np.clip(albedo * 255.0 + 0.5, 0, 255).astype(np.uint8)


def wrinkle_slopes(size: int = 256) -> np.ndarray:
    """``(size, size, 2)`` uint8 slopes (x, y) of a creased foil height field, 128 = flat."""
    rng = np.random.default_rng(WRINKLE_TEXTURE_SEED)
    creases = 1.0 - np.abs(periodic_noise((size, size), 3.0, rng))  # ridged: sharp folds
    height = creases + 0.6 * periodic_noise((size, size), 3.6, rng)
    gx = 0.5 * (np.roll(height, -1, axis=1) - np.roll(height, 1, axis=1))
    gy = 0.5 * (np.roll(height, -1, axis=0) - np.roll(height, 1, axis=0))
    scale = np.percentile(np.abs(np.stack((gx, gy))), 98)
    return _encode_slopes(np.stack((gx, gy), axis=-1) / scale)


def _encode_slopes(slopes: np.ndarray) -> np.ndarray:
    """``(..., 2)`` slopes in ``[-1, 1]`` → uint8 with 128 = flat."""
    return np.round(np.clip(slopes, -1.0, 1.0) * 127.0 + 128.0).astype(np.uint8)


def crinkle_slopes(size: int = 256, cells: int = 12) -> np.ndarray:
    """``(size, size, 2)`` uint8 slopes of crinkled foil: flat facets with random tilts.

    A periodic Voronoi tiling of ``cells × cells`` jittered sites; each facet has one
    random slope (σ 0.45 per axis, in units of the full ±1 range) plus a slight bulge
    towards its site, so neighbouring facets meet at creases.
    """
    rng = np.random.default_rng(CRINKLE_TEXTURE_SEED)
    pitch = size / cells
    sites = (np.stack(np.meshgrid(np.arange(cells), np.arange(cells), indexing="ij"), -1)
             + rng.uniform(0.1, 0.9, (cells, cells, 2))) * pitch  # fmt: skip
    tilt = rng.normal(0.0, 0.45, (cells, cells, 2))
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64) + 0.5
    best = np.full((size, size), np.inf)
    slopes = np.zeros((size, size, 2))
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            iy = (np.floor(yy / pitch).astype(int) + dy) % cells
            ix = (np.floor(xx / pitch).astype(int) + dx) % cells
            site = sites[iy, ix]  # (size, size, 2), unwrapped towards this pixel
            sy = site[..., 0] + np.round((yy - site[..., 0]) / size) * size
            sx = site[..., 1] + np.round((xx - site[..., 1]) / size) * size
            d2 = (yy - sy) ** 2 + (xx - sx) ** 2
            closer = d2 < best
            best = np.where(closer, d2, best)
            bulge = 0.35 * np.stack((xx - sx, yy - sy), -1) / pitch
            slopes = np.where(closer[..., None], tilt[iy, ix] + bulge, slopes)
    return _encode_slopes(slopes)
