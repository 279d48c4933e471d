"""The three illumination domains: per-image scene, optics and sensor parameters.

``synthetic``
    (train and validation; the training domain, unchanged) the CAD materials, a sun-like
    directional key light with shadows (not from far behind the target: the camera-frame
    z of its direction is at most 0.3), an Earth-albedo fill from the Earth's direction,
    the Earth in the background of about half of the images, an ideal lens and sensor.
``lightbox``
    (like SPEED+'s lightbox HIL domain) the **mock-up** materials
    (:mod:`~paidvit.synth.materials`) lit by large diffuse light boxes (Earth-albedo
    simulators) clustered on one side of the target, no hard shadows but a dim far side,
    the boxes and the dark lab mirrored in every specular surface, a defocused lens with
    vignetting, a gamma response curve, raised black level and a noisy sensor with
    column fixed-pattern noise, black background.
``sunlamp``
    (like SPEED+'s sunlamp HIL domain) the mock-up lit by one very strong lamp whose beam
    covers only part of the body (the rest in deep shadow) and is brightest on its axis
    (a hot spot), the lamp's disc and a dark room mirrored in the foil (glints),
    saturated highlights that bloom along the sensor columns, an optical halo, glare
    streaks and lens-flare ghosts (also of the lamp itself when it is near the field of
    view), veiling glare, defocus, vignetting, another response curve and
    shot-noise-dominated noise, black background.

All directions are camera-frame unit vectors pointing from the scene *towards* the
light. Every value is drawn from the image's own ``rng``, so an image depends only on
(seed, split, index); the synthetic domain draws exactly what it always drew.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from .materials import CAD_MATERIALS, MOCKUP_MATERIALS, MaterialSet
from .poses import uniform_rotations

Domain = Literal["synthetic", "lightbox", "sunlamp"]
DOMAIN_NAMES: tuple[str, ...] = ("synthetic", "lightbox", "sunlamp")
MAX_FILL_LIGHTS = 4
MAX_ENV_LOBES = 6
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
class Environment:
    """What mirror-like surfaces reflect: bright discs on the sphere of directions (light
    boxes, the lamp, a lit wall) over a dim room whose radiance grades along one axis.

    Attributes:
        lobe_dirs: ``(L, 3)`` camera-frame centre directions, ``L <= MAX_ENV_LOBES``.
        lobe_radius_deg: ``(L,)`` angular radii.
        lobe_edge_deg: ``(L,)`` half width of the soft edge.
        lobe_radiance: ``(L,)`` radiance (1.0 = full scale for a white mirror).
        room_dir: ``(3,)`` the direction in which the room is brightest.
        room_radiance: ``(dark side, bright side)`` radiance of the room.
        key_lobe: lobe 0 is the key light itself (shadowed and beam-limited like it).
    """

    lobe_dirs: np.ndarray
    lobe_radius_deg: np.ndarray
    lobe_edge_deg: np.ndarray
    lobe_radiance: np.ndarray
    room_dir: np.ndarray
    room_radiance: tuple[float, float]
    key_lobe: bool = False


@dataclass(frozen=True)
class Beam:
    """A lamp beam narrower than the target: the key light falls off outside a cylinder
    along its direction.

    Attributes:
        offset_m: ``(3,)`` camera-frame offset of the beam axis from the body's bounding
            centre (only its part across the beam matters).
        radius_m: radius of the lit core.
        edge_m: width of the soft edge (irradiance → 0 over ``[radius, radius + edge]``).
        falloff: the lamp's hot spot: across the core the irradiance is
            ``(1 − falloff · (r/radius)²) / (1 − falloff/2)`` at a distance ``r`` from the
            axis — brighter on the axis, dimmer at the edge, the same mean over the core
            (the lamp's power is only redistributed); 0 = a flat core.
    """

    offset_m: np.ndarray
    radius_m: float
    edge_m: float
    falloff: float = 0.0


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
        environment: what mirror-like materials reflect (None: nothing).
        beam: the key light's beam (None: it lights everything).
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
    environment: Environment | None = None
    beam: Beam | None = None


@dataclass(frozen=True)
class OpticsEffects:
    """What the lens does to the image of one frame (all 0: an ideal pinhole).

    Attributes:
        aperture_m: entrance-pupil diameter; with ``focus_m`` it sets the defocus disc
            (circle of confusion) of a target at depth ``d``:
            radius ``0.5 · aperture_m · f_px · |1/focus_m − 1/d|`` pixels (0 = in focus).
        focus_m: focus distance.
        vignetting: extra (mechanical) fall-off at the image corner, ``0–1``, on top of
            the natural cos⁴ law (which applies whenever this is > 0).
        bloom: strength of the blurred over-exposure halo (0 = none).
        glare: strength of the glare streaks from over-exposed pixels (0 = none).
        glare_angle_deg: orientation of the streak pair, degrees.
        ghosts: strength of the lens-flare ghosts of over-exposed regions and of the
            lamp near the field of view (0 = none).
        veiling: strength of the veiling glare of a lamp near the field of view.
    """

    aperture_m: float = 0.0
    focus_m: float = 5.0
    vignetting: float = 0.0
    bloom: float = 0.0
    glare: float = 0.0
    glare_angle_deg: float = 0.0
    ghosts: float = 0.0
    veiling: float = 0.0


@dataclass(frozen=True)
class SensorEffects:
    """What the sensor does to the irradiance of one image (defaults: an ideal sensor).

    Applied in this order (:mod:`paidvit.synth.sensor`): blooming, shot noise, gain and
    black level, read noise and column fixed-pattern noise, the response curve.

    Attributes:
        blooming: length of the charge spill of saturated pixels along their column, as a
            fraction of the image height per unit of over-exposure (0 = none).
        shot_noise: photon noise, variance ``shot_noise · x`` for a signal of ``x`` grey
            levels (0 = none).
        gain: contrast multiplier.
        black_level: added offset, grey levels (0–255).
        noise_sigma: Gaussian read noise σ, grey levels (0 = none).
        column_noise: σ of the sensor's fixed column offsets, grey levels (0 = none).
        gamma: response curve ``y = x^(1/gamma)`` with a linear toe (1 = linear).
    """

    blooming: float = 0.0
    shot_noise: float = 0.0
    gain: float = 1.0
    black_level: float = 0.0
    noise_sigma: float = 0.0
    column_noise: float = 0.0
    gamma: float = 1.0


class DomainSample(NamedTuple):
    """Everything one image of a domain is rendered with."""

    lighting: Lighting
    materials: MaterialSet
    optics: OpticsEffects = OpticsEffects()
    sensor: SensorEffects = SensorEffects()


def random_direction(rng: np.random.Generator) -> np.ndarray:
    """``(3,)`` unit vector uniform on the sphere."""
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def direction_near(
    axis: np.ndarray, max_deg: float, rng: np.random.Generator, min_deg: float = 0.0
) -> np.ndarray:
    """``(3,)`` unit vector uniform on the ring ``min_deg``–``max_deg`` around ``axis``."""
    z = rng.uniform(np.cos(np.deg2rad(max_deg)), np.cos(np.deg2rad(min_deg)))
    phi = rng.uniform(0.0, 2 * np.pi)
    e1 = np.cross(axis, (1.0, 0.0, 0.0) if abs(axis[0]) < 0.9 else (0.0, 1.0, 0.0))
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    s = np.sqrt(1.0 - z * z)
    return z * axis + s * (np.cos(phi) * e1 + np.sin(phi) * e2)


def cap_solid_angle(radius_deg: float | np.ndarray) -> float | np.ndarray:
    """Solid angle (sr) of a cap of angular radius ``radius_deg``."""
    return 2 * np.pi * (1.0 - np.cos(np.deg2rad(radius_deg)))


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
    """A uniform direction with ``z <= max_z`` (0.3: the light at most ~17° behind the
    target; 0: on the camera's side of it)."""
    while True:
        d = random_direction(rng)
        if d[2] <= max_z:
            return d


def _synthetic(rng: np.random.Generator) -> DomainSample:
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
    return DomainSample(light, CAD_MATERIALS, OpticsEffects(), SensorEffects())


FOCUS_M = (2.0, 4.0)
"""The HIL camera is focused near the close end of the approach *(choice)*: a target
at another depth is out of focus by ``|1/focus − 1/depth|`` (up to 0.4 diopters)."""
LIGHTBOX_SPREAD_DEG = 55.0
"""The light boxes sit within this angle of the cluster's axis (one side of the target)."""


def _lightbox(rng: np.random.Generator) -> DomainSample:
    axis = _front_lit_direction(rng)
    dirs = [direction_near(axis, LIGHTBOX_SPREAD_DEG, rng) for _ in range(MAX_FILL_LIGHTS + 1)]
    irradiance = rng.uniform(0.15, 0.35, MAX_FILL_LIGHTS + 1)
    irradiance[0] = rng.uniform(0.3, 0.5)  # the strongest box is the key light
    radius = rng.uniform(18.0, 30.0, MAX_FILL_LIGHTS + 1)
    fill_dirs, fill = _fills(dirs[1:], list(irradiance[1:]))
    environment = Environment(
        lobe_dirs=np.stack(dirs),
        lobe_radius_deg=radius,
        lobe_edge_deg=rng.uniform(2.0, 6.0, MAX_FILL_LIGHTS + 1),
        lobe_radiance=irradiance / cap_solid_angle(radius),
        room_dir=axis,
        room_radiance=(rng.uniform(0.005, 0.02), rng.uniform(0.03, 0.08)),
    )
    light = Lighting(
        key_dir=dirs[0],
        key_intensity=float(irradiance[0]),
        fill_dirs=fill_dirs,
        fill_intensity=fill,
        ambient=rng.uniform(0.01, 0.04),
        shadows=False,
        specular_gain=rng.uniform(1.0, 1.5),
        shininess_scale=1.0,
        earth=None,
        environment=environment,
    )
    optics = OpticsEffects(
        aperture_m=rng.uniform(0.004, 0.008),
        focus_m=rng.uniform(*FOCUS_M),
        vignetting=rng.uniform(0.2, 0.45),
    )
    sensor = SensorEffects(
        shot_noise=rng.uniform(1.5, 3.5),
        gain=rng.uniform(0.6, 0.8),
        black_level=rng.uniform(12.0, 25.0),
        noise_sigma=rng.uniform(4.0, 10.0),
        column_noise=rng.uniform(0.5, 1.5),
        gamma=rng.uniform(1.3, 1.8),
    )
    return DomainSample(light, MOCKUP_MATERIALS, optics, sensor)


LAMP_RADIUS_DEG = (0.6, 1.2)
"""Angular radius of the lamp's disc as seen from the target *(choice)*."""


AGAINST_THE_LAMP = 0.2
"""Fraction of sunlamp images taken against the lamp: the lamp behind the target, between
:data:`LAMP_OFF_AXIS_DEG` of the optical axis (lamp flare, a backlit target) *(choice)*."""
LAMP_OFF_AXIS_DEG = (24.0, 40.0)
"""Never in the field of view (half-diagonal 20.5°), close enough to flare."""


BEAM_RADIUS_M = (0.12, 0.4)
BEAM_OFFSET_M = (0.1, 0.35)
"""The sunlamp beam's core radius and the distance of its axis from the body's centre
*(choice)*: the beam covers part of the 0.74 m × 0.77 m panel."""
BEAM_FALLOFF = (0.5, 0.9)
"""The lamp's hot spot *(choice)*: a reflector lamp's beam is brightest on its axis
(1.3–1.8× the core's mean irradiance); at the core's edge it is 10–50 % of the axis's,
then falls to 0 over the soft edge."""


def _lamp_direction(rng: np.random.Generator) -> np.ndarray:
    """The lamp: against it in :data:`AGAINST_THE_LAMP` of the images, else on the camera's
    side of the target (so that what the camera sees of the target can be lit)."""
    if rng.uniform() >= AGAINST_THE_LAMP:
        return _front_lit_direction(rng, max_z=0.0)
    near, far = LAMP_OFF_AXIS_DEG
    return direction_near(np.array((0.0, 0.0, 1.0)), far, rng, min_deg=near)


def _sunlamp(rng: np.random.Generator) -> DomainSample:
    key = _lamp_direction(rng)
    intensity = rng.uniform(3.0, 6.0)
    lamp_radius = rng.uniform(*LAMP_RADIUS_DEG)
    wall = random_direction(rng)  # the wall patch the lamp lights behind the target
    wall_radius = rng.uniform(30.0, 50.0)
    environment = Environment(
        lobe_dirs=np.stack((key, wall)),
        lobe_radius_deg=np.array((lamp_radius, wall_radius)),
        lobe_edge_deg=np.array((0.2, 10.0)),
        lobe_radiance=np.array(
            (intensity / cap_solid_angle(lamp_radius), rng.uniform(0.005, 0.03))
        ),
        room_dir=random_direction(rng),
        room_radiance=(0.0, rng.uniform(0.0, 0.008)),
        key_lobe=True,
    )
    offset = random_direction(rng) * rng.uniform(*BEAM_OFFSET_M)
    beam = Beam(
        offset_m=offset,
        radius_m=rng.uniform(*BEAM_RADIUS_M),
        edge_m=rng.uniform(0.05, 0.15),
        falloff=rng.uniform(*BEAM_FALLOFF),
    )
    fill_dirs, fill = _fills([], [])
    light = Lighting(
        key_dir=key,
        key_intensity=intensity,
        fill_dirs=fill_dirs,
        fill_intensity=fill,
        ambient=rng.uniform(0.0, 0.01),
        shadows=True,
        specular_gain=1.5,
        shininess_scale=1.0,
        earth=None,
        environment=environment,
        beam=beam,
    )
    optics = OpticsEffects(
        aperture_m=rng.uniform(0.003, 0.006),
        focus_m=rng.uniform(*FOCUS_M),
        vignetting=rng.uniform(0.15, 0.35),
        bloom=rng.uniform(0.3, 0.8),
        glare=rng.uniform(0.1, 0.3),
        glare_angle_deg=rng.uniform(0.0, 180.0),
        ghosts=rng.uniform(0.3, 1.0),
        veiling=rng.uniform(0.3, 1.0),
    )
    sensor = SensorEffects(
        blooming=rng.uniform(0.01, 0.03),
        shot_noise=rng.uniform(0.5, 1.2),
        black_level=rng.uniform(2.0, 6.0),
        noise_sigma=rng.uniform(0.5, 1.5),
        column_noise=rng.uniform(0.3, 0.8),
        gamma=rng.uniform(1.0, 1.4),
    )
    return DomainSample(light, MOCKUP_MATERIALS, optics, sensor)


_SAMPLERS = {"synthetic": _synthetic, "lightbox": _lightbox, "sunlamp": _sunlamp}


def sample_domain(domain: str, rng: np.random.Generator) -> DomainSample:
    """The lighting, materials, optics and sensor of one image of ``domain``."""
    if domain not in _SAMPLERS:
        raise ValueError(f"unknown domain {domain!r}; expected one of {DOMAIN_NAMES}")
    return _SAMPLERS[domain](rng)
