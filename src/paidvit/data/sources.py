"""Where a sample's pixels come from: the raw SPEED+ files (this module) or a crop cache.

A source opens one record and gives the target outline, the mask (as an
:class:`~paidvit.data.images.ImageSource`, only when mask targets are wanted) and, once
the views' crops are known, the image to warp each view from. The raw source decodes the
JPEG once per sample, at the largest reduction that every view's crop allows
(``data.reduced_decode``) and only where the views' warps read (``data.region_decode``);
it takes the mask's outline and pixels from the split's
:class:`~paidvit.data.mask_index.MaskIndex` when it has the mask (else from the PNG) and
an FPM partner from the split's :class:`~paidvit.data.thumb_index.ThumbIndex` when it
has the image (else from a 1/8 decode of the JPEG: the same pixels).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
from torch import Tensor

from ..errors import UserError
from ..geometry import resize_affine
from .fpm import PARTNER_REDUCTION
from .images import (
    ImageSource,
    footprint,
    mask_outline,
    read_gray,
    read_gray_region,
    read_mask,
    reduction_for,
)
from .mask_index import MaskIndex
from .speedplus import Camera, SampleRecord
from .thumb_index import ThumbIndex
from .views import Outline, ViewGeometry, keypoint_outline, mask_outline_points

logger = logging.getLogger(__name__)

_FULL = resize_affine(torch.tensor(1.0, dtype=torch.float64))


@dataclass
class OpenedSample:
    """One record, opened.

    Attributes:
        outline: the target outline in full-image pixels.
        mask: the binarised mask (0/255), or None when the record has none or no mask
            target is wanted.
        images: ``(views, out_size) → one ImageSource per view`` to warp it from.
    """

    outline: Outline
    mask: ImageSource | None
    images: Callable[[list[ViewGeometry], int], list[ImageSource]]


class SampleSource(Protocol):
    def open(self, record: SampleRecord, R_cam_obj: Tensor, t_cam_obj: Tensor) -> OpenedSample:
        """Open a record whose label pose is ``(R_cam_obj (3, 3), t_cam_obj (3,))``."""
        ...

    def partner(self, record: SampleRecord) -> np.ndarray:
        """The record's whole image at 1/8 scale (uint8), for FPM."""
        ...


def outline_of(
    hull: np.ndarray | None,
    record: SampleRecord,
    R_cam_obj: Tensor,
    t_cam_obj: Tensor,
    camera: Camera,
) -> Outline:
    """The mask hull's outline, or the keypoints' (warning once if a mask is empty)."""
    if hull is not None:
        return mask_outline_points(hull)
    if record.mask_path is not None:
        logger.warning("%s: empty mask; box taken from the keypoints", record.mask_path)
    return keypoint_outline(R_cam_obj, t_cam_obj, camera)


@contextmanager
def _damaged_file_hint(record: SampleRecord) -> Iterator[None]:
    """A file that fails to decode while loading: name its entry and the way around it."""
    try:
        yield
    except UserError as exc:
        raise UserError(
            f"{exc} ({record.domain} entry {record.entry}; `paidvit data check` "
            "lists every damaged file, --skip-bad trains without them)"
        ) from None


class RawSource:
    """Samples decoded from the SPEED+ files.

    Args:
        camera: the dataset's camera.
        reduced_decode: decode JPEGs at reduced scale when every view's crop allows.
        region_decode: decode only the part of the JPEG that the views' warps read
            (the same pixels; ``data.region_decode``).
        rotated_views: the mask outline must bound the mask in rotated frames (the
            convex hull); False takes the bounding rectangle's corners (cheaper).
        mask_index: where to read masks without decoding them (None: decode the PNGs).
        mask_targets: give the mask (for mask targets); False reads only the outline.
        thumb_index: where to read FPM partners without decoding them (None: decode).
    """

    def __init__(
        self,
        camera: Camera,
        reduced_decode: bool,
        rotated_views: bool = True,
        mask_index: MaskIndex | None = None,
        mask_targets: bool = True,
        thumb_index: ThumbIndex | None = None,
        region_decode: bool = True,
    ) -> None:
        self.camera = camera
        self.thumb_index = thumb_index
        self.reduced_decode, self.region_decode = reduced_decode, region_decode
        self.rotated_views = rotated_views
        self.mask_index, self.mask_targets = mask_index, mask_targets

    def _mask(self, record: SampleRecord) -> tuple[np.ndarray | None, ImageSource | None]:
        """The mask's outline points (hull or box corners) and, if wanted, its pixels."""
        entry = self.mask_index.entry(record.mask_path) if self.mask_index is not None else None
        if entry is not None:
            hull = entry.hull if self.rotated_views else entry.corners()
            return hull, entry.box_source() if self.mask_targets else None
        with _damaged_file_hint(record):
            mask = read_mask(record.mask_path)
        pixels = ImageSource(mask, _FULL) if self.mask_targets else None
        return mask_outline(mask, self.rotated_views), pixels

    def open(self, record: SampleRecord, R_cam_obj: Tensor, t_cam_obj: Tensor) -> OpenedSample:
        hull, mask_source = None, None
        if record.mask_path is not None:
            hull, mask_source = self._mask(record)
        outline = outline_of(hull, record, R_cam_obj, t_cam_obj, self.camera)

        def images(geoms: list[ViewGeometry], out_size: int) -> list[ImageSource]:
            return [self.decode(record, geoms, out_size)] * len(geoms)

        return OpenedSample(outline, mask_source, images)

    def decode(self, record: SampleRecord, geoms: list[ViewGeometry], out_size: int) -> ImageSource:
        """The image decoded once, at the largest reduction all the views allow, and
        (``region_decode``) only where their warps read."""
        r = 1
        if self.reduced_decode:
            r = reduction_for(min(float(g.crop[2]) for g in geoms), out_size)
        with _damaged_file_hint(record):
            if self.region_decode:
                box = footprint([g.image_to_input(out_size) for g in geoms], out_size)
                return read_gray_region(record.image_path, r, box)
            return read_gray(record.image_path, r)

    def partner(self, record: SampleRecord) -> np.ndarray:
        if self.thumb_index is not None:
            thumb = self.thumb_index.thumb(record.image_path)
            if thumb is not None:
                return thumb
        with _damaged_file_hint(record):
            return read_gray(record.image_path, PARTNER_REDUCTION).pixels
