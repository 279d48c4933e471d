"""Raw images in, normalised model inputs out: decoding, grey conversion, crop warping.

Images are handled as single-channel ``float32`` arrays ``(H, W)`` in ``[0, 1]`` (the data
pipeline's convention): 8-bit inputs are divided by 255, 16-bit inputs by 65535, colour
inputs are converted to grey (ITU-R BT.601 weights, OpenCV's ``cvtColor``), an alpha
channel is dropped. A crop ``(crop_cx, crop_cy, s)`` (full-image pixels,
docs/conventions.md §4) becomes
a model input of ``S × S`` pixels with the data pipeline's one warp per view; pixels
outside the image are 0. Large crops (side ≥ 2·S, e.g. the whole-image crop of
localisation pass 1) are warped from the image shrunk by the same power of two (≤ 8) the
training pipeline's reduced-scale JPEG decoding uses, here by area averaging (which also
works for PNG/TIFF and 16-bit data); the affine accounts for it, so the geometry is exact.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..config import ModelConfig
from ..errors import UserError
from ..files import regular_file
from ..geometry import crop_to_input_affine, resize_affine

IMAGE_SUFFIXES: tuple[str, ...] = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp", ".pgm")
"""File suffixes taken from a folder (case-insensitive)."""


def to_gray_float(image: np.ndarray, channel_order: str = "rgb") -> np.ndarray:
    """An image array → grey ``float32`` ``(H, W)`` in ``[0, 1]``.

    Args:
        image: ``(H, W)``, ``(H, W, 1)``, ``(H, W, 3)`` or ``(H, W, 4)``; ``uint8``
            (÷255), ``uint16`` (÷65535) or floating point already in ``[0, 1]``.
        channel_order: ``"rgb"`` (numpy/PIL convention) or ``"bgr"`` (``cv2.imread``).
    Raises:
        UserError: for another shape or dtype.
    """
    import cv2

    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim == 3 and arr.shape[2] in (3, 4):
        arr = arr[..., :3]
        if arr.dtype not in (np.uint8, np.uint16):
            arr = arr.astype(np.float32)
        code = cv2.COLOR_RGB2GRAY if channel_order == "rgb" else cv2.COLOR_BGR2GRAY
        arr = cv2.cvtColor(np.ascontiguousarray(arr), code)
    if arr.ndim != 2 or min(arr.shape) < 1:
        raise UserError(f"expected a grey or RGB image (H, W[, 1|3|4]), got shape {image.shape}")
    if arr.dtype == np.uint8:
        return arr.astype(np.float32) / np.float32(255.0)
    if arr.dtype == np.uint16:
        return arr.astype(np.float32) / np.float32(65535.0)
    if np.issubdtype(arr.dtype, np.floating):
        arr = arr.astype(np.float32)
        low, high = float(arr.min()), float(arr.max())
        if not (0.0 <= low and high <= 1.0):  # also False for NaN
            raise UserError(f"a floating-point image must hold values in [0, 1], got "
                            f"[{low:g}, {high:g}]")  # fmt: skip
        return arr
    raise UserError(f"unsupported image dtype {arr.dtype} (expected uint8, uint16 or float)")


def read_image(path: str | Path) -> np.ndarray:
    """Decode an image file (8/16-bit, grey/RGB) → grey ``float32`` ``(H, W)`` in ``[0, 1]``.

    Decoding is strict (:func:`paidvit.data.decoding.decode_any`: the header's size is
    checked first, a damaged JPEG or PNG is refused); a JPEG's grey is libjpeg's luma, as
    in training. A floating-point image (TIFF) must hold values in ``[0, 1]``.

    Raises:
        UserError: when the file is missing, cannot be decoded or is out of range.
    """
    from ..data.decoding import decode_any

    path = regular_file(path, "image", missing="image not found")
    decoded = decode_any(path)
    try:
        return to_gray_float(decoded, channel_order="bgr")
    except UserError as exc:
        raise UserError(f"{path}: {exc}") from None


def list_images(paths: Sequence[str | Path]) -> list[Path]:
    """Image files named by ``paths``: files as given, folders expanded (sorted, non-recursive).

    Raises:
        UserError: for a path that does not exist or a folder without images.
    """
    found: list[Path] = []
    for item in map(Path, paths):
        if item.is_dir():
            files = sorted(p for p in item.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if not files:
                raise UserError(f"{item}: no image files ({', '.join(IMAGE_SUFFIXES)})")
            found.extend(files)
        elif item.exists():
            found.append(item)
        else:
            raise UserError(f"{item}: no such file or folder")
    return found


def warp_crop(gray: np.ndarray, crop: Tensor, out_size: int) -> np.ndarray:
    """Resample the crop ``(3,)`` = ``(crop_cx, crop_cy, s)`` of ``gray`` ``(H, W)``.

    Returns:
        ``float32`` ``(out_size, out_size)``: the data pipeline's single bilinear warp
        (:func:`paidvit.data.images.warp`) with the affine of
        :func:`paidvit.geometry.crop_to_input_affine`, from the image area-shrunk by
        :func:`paidvit.data.images.reduction_for` (see the module docstring); outside the
        image = 0.
    """
    import cv2

    from ..data.images import ImageSource, reduction_for, warp

    crop64 = crop.detach().to("cpu", torch.float64)
    r = reduction_for(float(crop64[2]), out_size)
    pixels = np.ascontiguousarray(gray, dtype=np.float32)
    if r > 1:
        h, w = pixels.shape
        padded = np.pad(pixels, ((0, -h % r), (0, -w % r)))  # zeros, as outside the image
        pixels = cv2.resize(padded, None, fx=1 / r, fy=1 / r, interpolation=cv2.INTER_AREA)
    source = ImageSource(pixels, resize_affine(torch.tensor(1.0 / r, dtype=torch.float64)))
    return warp(source, crop_to_input_affine(crop64, out_size), out_size)


@dataclass(frozen=True)
class InputSpec:
    """How a model wants its crops: input side and the backbone's normalisation.

    Attributes:
        img_size: the square input side S, pixels.
        mean, std: 3 values each (RGB, ``[0, 1]`` units), timm's data config of the backbone.
    """

    img_size: int
    mean: tuple[float, float, float]
    std: tuple[float, float, float]

    @classmethod
    def from_model_config(cls, model_cfg: ModelConfig) -> InputSpec:
        from ..models import backbone_mean_std

        mean, std = backbone_mean_std(model_cfg.backbone)
        return cls(model_cfg.backbone.img_size, tuple(mean), tuple(std))  # type: ignore[arg-type]


def make_inputs(grays: Sequence[np.ndarray], crops: Tensor, spec: InputSpec) -> Tensor:
    """Model inputs ``(B, 3, S, S)`` float32 for B grey images and their crops ``(B, 3)``.

    Each crop is resampled with :func:`warp_crop`; the three identical channels are
    normalised with ``spec.mean`` and ``spec.std``.
    """
    S = spec.img_size
    patches = [warp_crop(g, c, S) for g, c in zip(grays, crops, strict=True)]
    x = torch.from_numpy(np.stack(patches))  # (B, S, S)
    m = torch.tensor(spec.mean, dtype=torch.float32).view(1, 3, 1, 1)
    s = torch.tensor(spec.std, dtype=torch.float32).view(1, 3, 1, 1)
    return (x.unsqueeze(1).expand(-1, 3, -1, -1) - m) / s  # (B, 3, S, S)
