"""Surface materials of the Tango: the CAD set of the synthetic domain, the mock-up set of
the hardware-in-the-loop (lightbox, sunlamp) domains.

SPEED+'s synthetic images are rendered from a CAD model with idealised textures; its
lightbox and sunlamp images photograph a physical mock-up whose surfaces are real
materials. The two sets differ where that matters for a grayscale camera:

* **MLI foil**: the CAD foil is a bright, silvery, gently wrinkled surface; the mock-up's
  aluminised Kapton is crinkled at a centimetre scale into small flat facets (a second,
  finer normal texture), reflects like a mirror (its surroundings and the lamp, see
  :class:`~paidvit.synth.domains.Environment`), and its highlights are anisotropic
  (stretched across the folds, which run mostly along one blanket direction) and
  coloured: gold-tinted Kapton reflects with the luminance of its tint, and its
  diffuse amber is dark in grayscale (:func:`luminance`).
* **Solar cells**: CAD cells are dark with a bright interconnect grid; the mock-up's are
  lighter, larger cells of varying shade framed by dark substrate gaps (the opposite
  contrast), under a cover glass that reflects its surroundings (Fresnel).
* **Radiators**: the CAD model draws the body's ±x sides as MLI; on the mock-up they
  carry optical-solar-reflector tiles (second-surface mirrors in a grid of white joints).
* **Antennas**: CAD rods are bright diffuse metal; the mock-up's are a darker, polished
  plating with a sharp highlight and mirror reflections.

A material set is fixed (the mock-up is one physical object), so it draws nothing from an
image's generator. Values are *(choice)*, chosen to look like the materials named above.
"""

from __future__ import annotations

from dataclasses import dataclass

from .tango import Material

LUMA_WEIGHTS = (0.2126, 0.7152, 0.0722)
"""Rec. 709 luminance of linear RGB: what a panchromatic grayscale sensor roughly records."""


def luminance(rgb: tuple[float, float, float]) -> float:
    """Grayscale reflectance of an RGB reflectance (linear), Rec. 709 weights."""
    return float(sum(w * c for w, c in zip(LUMA_WEIGHTS, rgb, strict=True)))


@dataclass(frozen=True)
class MaterialParams:
    """Shading of one material.

    Attributes:
        albedo: Lambert albedo (grayscale).
        specular: Blinn–Phong specular reflectance (glossy lobe of the lights).
        shininess: Blinn–Phong exponent.
        wrinkle: strength of the large-scale wrinkle normal texture (0 = flat).
        mirror: mirror reflectance at normal incidence (Schlick–Fresnel towards 1 at
            grazing angles) of the environment; 0 = reflects no environment.
    """

    albedo: float
    specular: float
    shininess: float
    wrinkle: float
    mirror: float = 0.0


@dataclass(frozen=True)
class CellPattern:
    """A grid of rectangular tiles (solar cells, radiator tiles) and the gaps between them.

    Attributes:
        cell_m: ``(x, y)`` tile pitch along the face's two axes, metres.
        gap: ``(x, y)`` gap width as a fraction of the pitch.
        gap_albedo, gap_specular: shading of the gaps.
        shade_jitter: relative albedo variation from tile to tile (± this fraction).
    """

    cell_m: tuple[float, float]
    gap: tuple[float, float]
    gap_albedo: float
    gap_specular: float
    shade_jitter: float = 0.0


@dataclass(frozen=True)
class MaterialSet:
    """The materials of one build of the spacecraft.

    Attributes:
        name: ``cad`` or ``mockup``.
        params: per :class:`~paidvit.synth.tango.Material`.
        crinkle: strength of the MLI's centimetre-scale facet normals (0: CAD foil).
        crinkle_period_m: side of one tile of the facet texture on the body, metres.
        anisotropy: MLI highlight exponent ratio across / along the folds (1 = isotropic).
        cells: the mock-up solar-cell pattern (None: the CAD cells and bright grid).
        radiator: the radiator tiles' material and pattern (None: no radiators).
    """

    name: str
    params: dict[Material, MaterialParams]
    crinkle: float = 0.0
    crinkle_period_m: float = 0.25
    anisotropy: float = 1.0
    cells: CellPattern | None = None
    radiator: tuple[MaterialParams, CellPattern] | None = None

    @property
    def is_mockup(self) -> bool:
        """Whether the set uses the mock-up shading paths (facets, patterns, mirrors)."""
        return self.cells is not None


CAD_MATERIALS = MaterialSet(
    name="cad",
    params={
        Material.MLI: MaterialParams(albedo=0.60, specular=0.9, shininess=70.0, wrinkle=0.45),
        Material.SOLAR: MaterialParams(albedo=0.10, specular=0.6, shininess=300.0, wrinkle=0.0),
        Material.PANEL: MaterialParams(albedo=0.40, specular=0.1, shininess=10.0, wrinkle=0.0),
        Material.METAL: MaterialParams(albedo=0.65, specular=1.0, shininess=50.0, wrinkle=0.0),
        Material.DARK: MaterialParams(albedo=0.03, specular=0.05, shininess=5.0, wrinkle=0.0),
    },
)
"""The synthetic domain's materials (unchanged since the first generator): solar cells dark
with a glassy glint and a bright interconnect grid (drawn by the shader), MLI specular
with wrinkled normals, antennas bright metal. No surface reflects the environment."""

GOLD_KAPTON_SPECULAR_RGB = (1.0, 0.78, 0.35)
"""Tint of the aluminised-Kapton reflection (gold)."""
AMBER_KAPTON_DIFFUSE_RGB = (0.45, 0.25, 0.08)
"""Tint of its diffuse (amber) scattering."""

MOCKUP_MATERIALS = MaterialSet(
    name="mockup",
    params={
        Material.MLI: MaterialParams(
            albedo=luminance(AMBER_KAPTON_DIFFUSE_RGB),
            specular=0.9 * luminance(GOLD_KAPTON_SPECULAR_RGB),
            shininess=150.0,
            wrinkle=0.25,
            mirror=luminance(GOLD_KAPTON_SPECULAR_RGB),
        ),
        Material.SOLAR: MaterialParams(
            albedo=0.24, specular=0.25, shininess=900.0, wrinkle=0.0, mirror=0.06
        ),
        Material.PANEL: MaterialParams(albedo=0.62, specular=0.3, shininess=30.0, wrinkle=0.0),
        Material.METAL: MaterialParams(
            albedo=0.18, specular=0.8, shininess=400.0, wrinkle=0.0, mirror=0.55
        ),
        Material.DARK: MaterialParams(albedo=0.02, specular=0.05, shininess=5.0, wrinkle=0.0),
    },
    crinkle=0.9,
    crinkle_period_m=0.22,
    anisotropy=4.0,
    cells=CellPattern(
        cell_m=(0.078, 0.040),
        gap=(0.08, 0.12),
        gap_albedo=0.035,
        gap_specular=0.02,
        shade_jitter=0.25,
    ),  # fmt: skip
    radiator=(
        MaterialParams(albedo=0.05, specular=0.4, shininess=600.0, wrinkle=0.0, mirror=0.8),
        CellPattern(cell_m=(0.04, 0.04), gap=(0.08, 0.08), gap_albedo=0.7, gap_specular=0.05),
    ),
)
"""The lightbox and sunlamp domains' materials (the physical mock-up), see the module
docstring; MLI: diffuse luminance 0.29, mirror 0.78 of the gold tint."""

RADIATOR_BOX_M = ((0.0, 0.05), (0.26, 0.25))
"""Where the radiator tiles sit on each ±x side of the body: ``((y0, z0), (y1, z1))``."""
