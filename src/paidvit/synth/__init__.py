"""Synthetic SPEED+-format data: a procedural Tango rendered in three illumination domains
(the CAD model in the synthetic training domain, the physical mock-up with real lens and
sensor effects in the lightbox- and sunlamp-like domains).

The embedded default dataset and the domain-shift laboratory: :func:`generate_dataset`
writes exactly the SPEED+ layout (``camera.json``, ``synthetic/{train,validation}.json``,
``lightbox/test.json``, ``sunlamp/test.json``, grayscale JPEG images, PNG masks), so the
one reader in :mod:`paidvit.data` serves real and synthetic data.

Public API:

* ``generate_dataset(out_dir, *, n_train, n_val, n_lightbox, n_sunlamp, size=(W, H),
  seed=0, workers=1, progress=True, pose_sampler=None, overwrite=False) -> SynthSummary``
  — byte-identical output for a seed whatever ``workers``.
* ``TangoRenderer(size=None, camera=None, domain="synthetic")`` with
  ``.render(R_cam_obj, t_cam_obj, rng) -> (image (H, W) uint8, mask (H, W) uint8)``:
  the reusable in-process renderer (one EGL context per process, created on first use;
  a renderer per domain is cheap), e.g. for fresh renders every epoch.
* Pose samplers (``.sample(rng, camera) -> (R_cam_obj, t_cam_obj)``):
  :class:`UniformPoseSampler` (full SO(3), 2–10 m, the default) and
  :class:`CorridorPoseSampler` (an approach corridor: attitude cone around a nominal
  apparent attitude, limited roll and range; parameters in its docstring).
* ``CameraModel`` / ``speedplus_camera(size)``: the SPEED+ camera scaled to any size
  (``camera.json``); :func:`distortion_remap` the exact lens-distortion resampling.
* ``draw_contact_sheet(root, out_png, n_per_domain)``: samples per domain with mask
  outline and projected keypoints, for any SPEED+-layout root.
* ``sample_domain(domain, rng) -> DomainSample`` (lighting, materials, optics, sensor of
  one image; :mod:`paidvit.synth.domains`), ``CAD_MATERIALS`` / ``MOCKUP_MATERIALS``
  (:mod:`paidvit.synth.materials`); ``TangoRenderer.render_with(R, t, sample, rng)``
  renders with explicit parameters, and :mod:`paidvit.synth.mechanisms` switches each
  HIL mechanism off.
* ``DomainStats``: mean intensity, saturated fraction, shadowed-foreground fraction,
  contrast, visible and seen keypoints (defined in :mod:`paidvit.synth.stats`).

Command line: ``paidvit synth OUT ...`` and ``paidvit synth sheet ROOT`` (see
:mod:`paidvit.synth.cli`). Names are imported lazily, so ``paidvit --help`` does not pay
for torch.
"""

# ruff: noqa: F401  (the TYPE_CHECKING imports are the static view of __all__)
from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "CameraModel": "camera",
    "DistortionRemap": "camera",
    "distortion_remap": "camera",
    "speedplus_camera": "camera",
    "SPLIT_DOMAINS": "dataset",
    "SynthSummary": "dataset",
    "generate_dataset": "dataset",
    "image_rngs": "dataset",
    "DOMAIN_NAMES": "domains",
    "DomainSample": "domains",
    "Environment": "domains",
    "Lighting": "domains",
    "OpticsEffects": "domains",
    "SensorEffects": "domains",
    "sample_domain": "domains",
    "CAD_MATERIALS": "materials",
    "MOCKUP_MATERIALS": "materials",
    "MaterialSet": "materials",
    "gl_context": "gl_scene",
    "CorridorPoseSampler": "poses",
    "PoseSampler": "poses",
    "UniformPoseSampler": "poses",
    "keypoints_inside": "poses",
    "Rendered": "renderer",
    "TangoRenderer": "renderer",
    "draw_contact_sheet": "sheet",
    "DomainStats": "stats",
    "ImageCounts": "stats",
    "image_counts": "stats",
    "TangoMesh": "tango",
    "build_tango_mesh": "tango",
}
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # static names for IDEs and type checkers
    from .camera import CameraModel, DistortionRemap, distortion_remap, speedplus_camera
    from .dataset import SPLIT_DOMAINS, SynthSummary, generate_dataset, image_rngs
    from .domains import (
        DOMAIN_NAMES,
        DomainSample,
        Environment,
        Lighting,
        OpticsEffects,
        SensorEffects,
        sample_domain,
    )
    from .gl_scene import gl_context
    from .materials import CAD_MATERIALS, MOCKUP_MATERIALS, MaterialSet
    from .poses import CorridorPoseSampler, PoseSampler, UniformPoseSampler, keypoints_inside
    from .renderer import Rendered, TangoRenderer
    from .sheet import draw_contact_sheet
    from .stats import DomainStats, ImageCounts, image_counts
    from .tango import TangoMesh, build_tango_mesh

__getattr__ = lazy_exports(__name__, _EXPORTS)
