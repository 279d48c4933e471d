"""Pose from raw images: two-pass localisation, the :class:`Predictor` API, ``paidvit predict``.

* :class:`Predictor` — ``Predictor.from_checkpoint(path, device="cpu")`` and
  ``.predict(image, camera=None, bbox=None) -> PoseResult``.
* :func:`localize` — pass 1, batched: the target's box from the mask head on a crop of
  the whole image; :func:`mask_to_box`; :class:`MaskBoxSource` plugs it into
  ``paidvit evaluate``. :func:`estimate_poses` — pass 2, batched, from boxes.
* Image handling — :func:`read_image` (8/16-bit, grey/RGB files), :func:`to_gray_float`,
  :func:`make_inputs` (crop warp + normalisation), :class:`InputSpec`.
* :func:`draw_pose_overlay` — the projected Tango wireframe and axes on the image.
* :class:`RotationEnsemble` — test-time rotation ensembles (``tta=K``, :mod:`.tta`).

Names are imported lazily, so ``paidvit --help`` does not pay for torch.
"""

# ruff: noqa: F401  (the TYPE_CHECKING imports are the static view of __all__)
from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "InputSpec": "images",
    "list_images": "images",
    "make_inputs": "images",
    "read_image": "images",
    "to_gray_float": "images",
    "warp_crop": "images",
    "MASK_THRESHOLD": "localization",
    "Localization": "localization",
    "localize": "localization",
    "mask_to_box": "localization",
    "whole_image_crop": "localization",
    "whole_image_box": "localization",
    "MaskBoxSource": "localization",
    "draw_pose_overlay": "overlay",
    "POSE_OUTPUT_NAMES": "predictor",
    "PoseResult": "predictor",
    "PoseEstimates": "predictor",
    "estimate_poses": "predictor",
    "Predictor": "predictor",
    "default_camera": "predictor",
    "resolve_camera": "predictor",
    "validate_box": "predictor",
    "StageTimer": "timing",
    "RotationEnsemble": "tta",
    "check_tta": "tta",
    "tta_angles": "tta",
}
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # static names for IDEs and type checkers
    from .images import InputSpec, list_images, make_inputs, read_image, to_gray_float, warp_crop
    from .localization import (
        MASK_THRESHOLD,
        Localization,
        MaskBoxSource,
        localize,
        mask_to_box,
        whole_image_box,
        whole_image_crop,
    )
    from .overlay import draw_pose_overlay
    from .predictor import (
        POSE_OUTPUT_NAMES,
        PoseEstimates,
        PoseResult,
        Predictor,
        default_camera,
        estimate_poses,
        resolve_camera,
        validate_box,
    )
    from .timing import StageTimer
    from .tta import RotationEnsemble, check_tta, tta_angles


__getattr__ = lazy_exports(__name__, _EXPORTS)
