"""Box sources: where a test crop's box comes from (docs/conventions.md §4).

Three sources, named as in ``--boxes``, ``metrics.json`` and ``predictions.csv``:

* ``truth`` — oracle boxes from the labels (the data pipeline's test crop around the
  mask box, or the projected keypoints' box). An upper bound, labelled as such in every
  table; never used by ``submit``.
* ``mask`` — the model's own two-pass localisation
  (:class:`paidvit.inference.MaskBoxSource`): no labels, needs a mask head.
* ``file`` — a user's boxes file (:mod:`paidvit.eval.boxes_file`): no labels.

A label-free source is any object with ``name``, ``description`` and ``boxes(records,
images) -> (B, 4)`` (:class:`BoxSource`); ``records`` have ``domain`` and ``filename``
(:class:`~paidvit.data.SampleRecord` or the label-free
:class:`~paidvit.data.unlabelled.ImageRecord`). :func:`label_free_source` builds the
``mask`` or ``file`` source for a model, the entry point of every command that must not
read test labels.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from torch import Tensor, nn

from ..config import Config
from ..data.speedplus import Camera
from ..errors import UserError
from .boxes_file import read_boxes_file

TRUTH, MASK, FILE = "truth", "mask", "file"
BOX_SOURCES: tuple[str, ...] = (TRUTH, MASK, FILE)
DESCRIPTIONS: dict[str, str] = {
    TRUTH: "oracle boxes from the test labels, an upper bound rather than a test protocol",
    MASK: "the model's own boxes from its two-pass mask-head localisation, no labels",
    FILE: "boxes from a user's boxes file, no labels",
    "submission": "the poses of a submission file, whatever boxes its maker used",
}
"""What each box source is, in the words of the tables and reports."""


class BoxSource(Protocol):
    """Boxes for crops that do not come from the labels.

    ``name`` (``mask``, ``file``, …) labels the results; ``boxes`` gives, for the records
    of one batch (with ``domain`` and ``filename``) and their grey images ``(H, W)``
    float32 in [0, 1], boxes ``(B, 4)`` = ``(x1, y1, x2, y2)`` in full-image pixels.
    """

    name: str
    description: str

    def boxes(self, records: Sequence[object], images: Sequence[np.ndarray]) -> Tensor: ...


class FileBoxSource:
    """The boxes of a validated boxes file, looked up by ``(domain, filename)``."""

    name = FILE

    def __init__(self, boxes: Mapping[tuple[str, str], Tensor], path: str | Path) -> None:
        self._boxes = dict(boxes)
        self.path = Path(path)
        self.description = f"boxes from the boxes file {self.path}, no labels"

    def boxes(self, records: Sequence[object], images: Sequence[np.ndarray]) -> Tensor:
        """Boxes ``(B, 4)`` float64 of the records (``images`` are not used)."""
        return torch.stack([self._boxes[(r.domain, r.filename)] for r in records])  # type: ignore[attr-defined]


def default_box_sources(model: nn.Module, boxes_file: str | Path | None = None) -> list[str]:
    """``truth`` and the model's own boxes (``mask``, with a mask head), or the file's."""
    if boxes_file is not None:
        return [TRUTH, FILE]
    return [TRUTH, MASK] if getattr(model, "mask_head", None) is not None else [TRUTH]


def with_refine(cfg: Config, refine: int | None) -> Config:
    """``cfg`` with ``eval.localize_refine = refine`` (``--refine N``; unchanged for None)."""
    if refine is None:
        return cfg
    return dataclasses.replace(cfg, eval=dataclasses.replace(cfg.eval, localize_refine=refine))


def check_box_sources(
    names: Sequence[str], model: nn.Module, boxes_file: str | Path | None
) -> None:
    """Raise :class:`UserError` for an unknown source or one the model or options cannot give."""
    for name in names:
        if name not in BOX_SOURCES:
            raise UserError(f"--boxes must be one of {list(BOX_SOURCES)}, got {name!r}")
    if MASK in names and getattr(model, "mask_head", None) is None:
        raise UserError(
            "--boxes mask: this model has no mask head (model.mask_head: false), so it cannot "
            "find the target by itself; use --boxes-file boxes.csv (or --boxes truth for "
            "oracle boxes)"
        )
    if (FILE in names) != (boxes_file is not None):
        raise UserError("--boxes file and --boxes-file FILE go together")


def label_free_source(
    name: str,
    model: nn.Module,
    cfg: Config,
    images: Mapping[str, Sequence[str]],
    camera: Camera,
    boxes_file: str | Path | None = None,
    folders: Mapping[str, str] | None = None,
) -> BoxSource:
    """The ``mask`` or ``file`` box source for ``model`` over ``images`` (domain → file names)
    taken with ``camera``.

    The boxes file is read and validated here, against exactly these images. The mask
    source refines its boxes ``cfg.eval.localize_refine`` times at the test pad.
    """
    check_box_sources([name], model, boxes_file)
    if name == TRUTH:
        raise ValueError("truth boxes come from the labels, not from a label-free source")
    if name == FILE:
        assert boxes_file is not None
        boxes = read_boxes_file(boxes_file, images, camera.image_size, folders)
        return FileBoxSource(boxes, boxes_file)
    from ..inference import InputSpec, MaskBoxSource

    spec = InputSpec.from_model_config(cfg.model)
    return MaskBoxSource(model, spec, refine=cfg.eval.localize_refine, camera=camera,
                         pad=cfg.data.pad)  # fmt: skip
