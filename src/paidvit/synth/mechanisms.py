"""The mechanisms that make the HIL-like domains hard, each one switchable off.

Every mechanism of the lightbox and sunlamp domains (:mod:`paidvit.synth.domains`) is an
entry of :data:`MECHANISMS`: what it models, the domain it is shown in, how to turn it off
in a :class:`~paidvit.synth.domains.DomainSample` (everything else unchanged), and the
image statistic it moves with its documented direction. Rendering the same pose and
generator with and without a mechanism isolates its effect: the pictures of docs/synth.md
(``benchmarks/synth_pictures.py``), the tests of each mechanism's direction and the
per-mechanism cost in ``benchmarks/bench_synth.py --mechanisms`` all come from here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from .domains import DomainSample
from .materials import CAD_MATERIALS
from .renderer import Rendered


@dataclass(frozen=True)
class Mechanism:
    """One switchable mechanism of a HIL-like domain.

    Attributes:
        name: short name (the docs' picture title).
        domain: the domain whose images show it (``lightbox`` or ``sunlamp``).
        what: what it models, one line.
        without: the sample with this mechanism turned off.
        statistic: a number of a rendered image that the mechanism moves.
        direction: +1 if the mechanism raises ``statistic``, −1 if it lowers it.
        statistic_name: what ``statistic`` measures, for the docs and test messages.
    """

    name: str
    domain: str
    what: str
    without: Callable[[DomainSample], DomainSample]
    statistic: Callable[[Rendered], float]
    direction: int
    statistic_name: str


def foreground_mean(r: Rendered) -> float:
    """Mean grey level of the spacecraft."""
    fg = r.mask >= 128
    return float(r.image[fg].mean()) if fg.any() else 0.0


def background_mean(r: Rendered) -> float:
    """Mean grey level outside the spacecraft."""
    return float(r.image[r.mask < 128].mean())


def background_std(r: Rendered) -> float:
    """Standard deviation of the grey levels outside the spacecraft."""
    return float(r.image[r.mask < 128].std())


def foreground_detail(r: Rendered) -> float:
    """Mean absolute Laplacian on the spacecraft's interior (fine detail, sharpness)."""
    import cv2

    inner = cv2.erode(r.mask, np.ones((5, 5), np.uint8)) >= 128
    lap = np.abs(cv2.Laplacian(r.image.astype(np.float32), cv2.CV_32F))
    return float(lap[inner].mean()) if inner.any() else 0.0


def shadowed_fraction(r: Rendered) -> float:
    """Fraction of the spacecraft's pixels that no light reaches directly."""
    fg = r.mask >= 128
    return float((r.unlit[fg] >= 128).mean()) if fg.any() else 0.0


def saturated_pixels(r: Rendered) -> float:
    """Number of pixels at or above 250 grey levels."""
    return float(np.count_nonzero(r.image >= 250))


def _optics(**off: float) -> Callable[[DomainSample], DomainSample]:
    return lambda s: s._replace(optics=replace(s.optics, **off))


def _sensor(**off: float) -> Callable[[DomainSample], DomainSample]:
    return lambda s: s._replace(sensor=replace(s.sensor, **off))


def _lighting(**off) -> Callable[[DomainSample], DomainSample]:
    return lambda s: s._replace(lighting=replace(s.lighting, **off))


def _beam(**off: float) -> Callable[[DomainSample], DomainSample]:
    return lambda s: s._replace(lighting=replace(s.lighting, beam=replace(s.lighting.beam, **off)))


MECHANISMS: tuple[Mechanism, ...] = (
    Mechanism(
        "mock-up materials", "lightbox",
        "the physical mock-up's MLI, solar cells, radiators and antennas instead of the CAD's",
        lambda s: s._replace(materials=CAD_MATERIALS), foreground_mean, -1,
        "spacecraft mean grey level (amber Kapton and plated rods are darker)",
    ),
    Mechanism(
        "foil crinkles", "sunlamp",
        "centimetre-scale facets and anisotropic, gold-tinted highlights of the MLI",
        lambda s: s._replace(materials=replace(s.materials, crinkle=0.0, anisotropy=1.0)),
        foreground_detail, +1, "spacecraft fine detail (mean |Laplacian|)",
    ),
    Mechanism(
        "environment reflections", "lightbox",
        "the light boxes, the lamp and the room mirrored in specular surfaces",
        _lighting(environment=None), foreground_mean, +1, "spacecraft mean grey level",
    ),
    Mechanism(
        "lamp beam", "sunlamp", "a lamp beam narrower than the target: partial illumination",
        _lighting(beam=None), shadowed_fraction, +1, "shadowed fraction of the spacecraft",
    ),
    Mechanism(
        "lamp hot spot", "sunlamp",
        "the lamp's beam brightest on its axis, dimmer towards its edge (same power)",
        _beam(falloff=0.0), foreground_mean, -1,
        "spacecraft mean grey level",
    ),
    Mechanism(
        "defocus", "lightbox", "the thin-lens circle of confusion of the target's depth",
        _optics(aperture_m=0.0), foreground_detail, -1,
        "spacecraft fine detail (mean |Laplacian|)",
    ),
    Mechanism(
        "vignetting", "lightbox", "cos⁴ and mechanical fall-off towards the image corners",
        _optics(vignetting=0.0), foreground_mean, -1, "spacecraft mean grey level",
    ),
    Mechanism(
        "halo and glare", "sunlamp", "over-exposed light spread by the lens: halo and streaks",
        _optics(bloom=0.0, glare=0.0), background_mean, +1, "background mean grey level",
    ),
    Mechanism(
        "lens flare", "sunlamp",
        "ghosts of the over-exposed regions and of a lamp near the view, veiling glare",
        _optics(ghosts=0.0, veiling=0.0), background_mean, +1, "background mean grey level",
    ),
    Mechanism(
        "blooming", "sunlamp", "charge of saturated pixels spilling along sensor columns",
        _sensor(blooming=0.0), saturated_pixels, +1, "saturated pixels",
    ),
    Mechanism(
        "response curve", "lightbox", "a gamma response with a toe instead of a linear one",
        _sensor(gamma=1.0), foreground_mean, +1, "spacecraft mean grey level",
    ),
    Mechanism(
        "noise model", "lightbox", "shot noise, read noise and column fixed-pattern noise",
        _sensor(shot_noise=0.0, noise_sigma=0.0, column_noise=0.0), background_std, +1,
        "background grey-level standard deviation",
    ),
)  # fmt: skip
"""Every mechanism, in the order of docs/synth.md."""


def mechanism(name: str) -> Mechanism:
    """The mechanism called ``name``; KeyError naming the known ones otherwise."""
    for m in MECHANISMS:
        if m.name == name:
            return m
    raise KeyError(f"unknown mechanism {name!r}; known: {[m.name for m in MECHANISMS]}")
