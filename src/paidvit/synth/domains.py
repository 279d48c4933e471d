"""The three illumination domains: per-image lighting and sensor parameters.

``synthetic``
    (train and validation) a sun-like directional key light with shadows (not from far
    behind the target: the camera-frame z of its direction is at most 0.3), an
    Earth-albedo fill from the Earth's direction, the Earth in the background of about
    half of the images, a clean sensor.
``lightbox``
    (like SPEED+'s lightbox HIL domain) several diffuse lights and no hard shadows,
    strong broad reflections on the MLI, low contrast (raised black level, reduced gain),
    sensor noise and optical blur, black background.
``sunlamp``
    (like SPEED+'s sunlamp HIL domain) one very strong lamp with hard self-shadows,
    saturated highlights with bloom and glare streaks, a dark background, little ambient.

All directions are camera-frame unit vectors pointing from the scene *towards* the
light. Every value is drawn from the image's own ``rng``, so an image depends only on
(seed, split, index).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from .poses import uniform_rotations

Domain = Literal["synthetic", "lightbox", "sunlamp"]
DOMAIN_NAMES: tuple[str, ...] = ("synthetic", "lightbox", "sunlamp")
MAX_FILL_LIGHTS = 4
EARTH_PROBABILITY = 0.5
"""Fraction of synthetic images with the Earth in the background *(choice)*."""


@dataclass(frozen=True)
class Earth:
    """The Earth behind the target, in Earth radii, camera frame.

    Attributes:
        centre: ``(3,)`` position of the Earth's centre (Earth radii).
        rotation: ``(3, 3)`` rotation of the texture (which continents face us).
    """

    centre: np.ndarray
    rotation: np.ndarray


@dataclass(frozen=True)
class Lighting:
    """Scene light of one image (radiance units: 1.0 is full scale before the sensor).

    Attributes:
        key_dir: ``(3,)`` direction to the key light (the sun or the lamp).
        key_intensity: key irradiance; a white Lambertian surface facing it reads this.
        fill_dirs: ``(MAX_FILL_LIGHTS, 3)`` directions of unshadowed fill lights.
        fill_intensity: ``(MAX_FILL_LIGHTS,)`` their irradiance (0 = off).
        ambient: uniform ambient irradiance.
        shadows: whether the key light casts shadows (shadow mapping).
        specular_gain: multiplies every material's specular reflectance.
        shininess_scale: multiplies every material's Blinn–Phong exponent (< 1: broader).
        earth: the background Earth, or None for black space.
    """

    key_dir: np.ndarray
    key_intensity: float
    fill_dirs: np.ndarray
    fill_intensity: np.ndarray
    ambient: float
    shadows: bool
    specular_gain: float
    shininess_scale: float
    earth: Earth | None


@dataclass(frozen=True)
class SensorEffects:
    """What the camera does to the rendered radiance of one image.

    Attributes:
        black_level: added offset, grey levels (0–255).
        gain: contrast multiplier applied before the offset.
        blur_sigma_px: Gaussian optical blur σ in output pixels (0 = none).
        noise_sigma: Gaussian read noise σ, grey levels (0 = none).
        bloom: strength of the blurred over-exposure halo added back (0 = none).
        glare: strength of the glare streaks from over-exposed pixels (0 = none).
        glare_angle_deg: orientation of the streak pair, degrees.
    """

    black_level: float = 0.0
    gain: float = 1.0
    blur_sigma_px: float = 0.0
    noise_sigma: float = 0.0
    bloom: float = 0.0
    glare: float = 0.0
    glare_angle_deg: float = 0.0


def random_direction(rng: np.random.Generator) -> np.ndarray:
    """``(3,)`` unit vector uniform on the sphere."""
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def _fills(dirs: list[np.ndarray], intensity: list[float]) -> tuple[np.ndarray, np.ndarray]:
    d = np.zeros((MAX_FILL_LIGHTS, 3))
    i = np.zeros(MAX_FILL_LIGHTS)
    for k, (direction, value) in enumerate(zip(dirs, intensity, strict=True)):
        d[k], i[k] = direction, value
    return d, i


def _earth(rng: np.random.Generator) -> Earth:
    """The Earth seen from 300–800 km altitude, its limb crossing or filling the view."""
    altitude = rng.uniform(300.0, 800.0) / 6371.0
    off_axis = np.deg2rad(rng.uniform(45.0, 80.0))  # angle between boresight and nadir
    phi = rng.uniform(0.0, 2 * np.pi)
    nadir = np.array(
        (np.sin(off_axis) * np.cos(phi), np.sin(off_axis) * np.sin(phi), np.cos(off_axis))
    )
    return Earth(centre=(1.0 + altitude) * nadir, rotation=uniform_rotations(rng, 1)[0])


def _front_lit_direction(rng: np.random.Generator, max_z: float = 0.3) -> np.ndarray:
    """A uniform direction with ``z <= max_z``: the light at most ~17° behind the target."""
    while True:
        d = random_direction(rng)
        if d[2] <= max_z:
            return d


def _synthetic(rng: np.random.Generator) -> tuple[Lighting, SensorEffects]:
    key = _front_lit_direction(rng)
    earth = _earth(rng) if rng.uniform() < EARTH_PROBABILITY else None
    albedo_dir = earth.centre / np.linalg.norm(earth.centre) if earth else random_direction(rng)
    fill_dirs, fill = _fills([albedo_dir], [rng.uniform(0.04, 0.25)])
    light = Lighting(
        key_dir=key,
        key_intensity=rng.uniform(1.0, 1.6),
        fill_dirs=fill_dirs,
        fill_intensity=fill,
        ambient=rng.uniform(0.01, 0.03),
        shadows=True,
        specular_gain=1.0,
        shininess_scale=1.0,
        earth=earth,
    )
    return light, SensorEffects()


def _lightbox(rng: np.random.Generator) -> tuple[Lighting, SensorEffects]:
    key = random_direction(rng)
    dirs = [random_direction(rng) for _ in range(MAX_FILL_LIGHTS)]
    fill_dirs, fill = _fills(dirs, list(rng.uniform(0.15, 0.35, MAX_FILL_LIGHTS)))
    light = Lighting(
        key_dir=key,
        key_intensity=rng.uniform(0.3, 0.5),
        fill_dirs=fill_dirs,
        fill_intensity=fill,
        ambient=rng.uniform(0.08, 0.15),
        shadows=False,
        specular_gain=rng.uniform(1.5, 2.5),
        shininess_scale=0.25,
        earth=None,
    )
    sensor = SensorEffects(
        black_level=rng.uniform(15.0, 30.0),
        gain=rng.uniform(0.55, 0.75),
        blur_sigma_px=rng.uniform(0.6, 1.6),
        noise_sigma=rng.uniform(2.0, 6.0),
    )
    return light, sensor


def _sunlamp(rng: np.random.Generator) -> tuple[Lighting, SensorEffects]:
    key = random_direction(rng)
    fill_dirs, fill = _fills([], [])
    light = Lighting(
        key_dir=key,
        key_intensity=rng.uniform(3.0, 6.0),
        fill_dirs=fill_dirs,
        fill_intensity=fill,
        ambient=rng.uniform(0.0, 0.01),
        shadows=True,
        specular_gain=1.5,
        shininess_scale=1.0,
        earth=None,
    )
    sensor = SensorEffects(
        noise_sigma=rng.uniform(0.5, 1.5),
        bloom=rng.uniform(0.3, 0.8),
        glare=rng.uniform(0.1, 0.3),
        glare_angle_deg=rng.uniform(0.0, 180.0),
    )
    return light, sensor


_SAMPLERS = {"synthetic": _synthetic, "lightbox": _lightbox, "sunlamp": _sunlamp}


def sample_domain(domain: str, rng: np.random.Generator) -> tuple[Lighting, SensorEffects]:
    """The lighting and sensor effects of one image of ``domain``."""
    if domain not in _SAMPLERS:
        raise ValueError(f"unknown domain {domain!r}; expected one of {DOMAIN_NAMES}")
    return _SAMPLERS[domain](rng)
