"""Strict image decoding: the header's dimensions first, then a decode that fails on damage.

OpenCV decodes a truncated JPEG or one with a corrupt body into grey garbage and only
prints libjpeg's warning on stderr; it decodes whatever dimensions a header claims (a
400 KB PNG can ask for 4 GB). Every image paidvit reads goes through here instead:

1. :func:`read_header` reads the format and size from the header alone (Pillow's
   ``Image.open`` parses the header without decoding; a JPEG that libjpeg-turbo's own
   header parser reads is not parsed again) and refuses more than
   :data:`~paidvit.constants.MAX_IMAGE_PIXELS` pixels before any pixel is decoded;
2. a JPEG is decoded by libjpeg-turbo through ``simplejpeg`` with ``strict=True``: every
   libjpeg warning ("Premature end of JPEG file", "Corrupt JPEG data: ...") is an error.
   Its pixels are bit-identical to OpenCV's ``IMREAD_GRAYSCALE`` and
   ``IMREAD_REDUCED_GRAYSCALE_r`` decodes (the same libjpeg DCT scaling);
3. a PNG's chunk structure is checked (every CRC, an ``IEND``): a CRC mismatch is
   libpng's warning for ancillary chunks, and OpenCV's decode (libpng's errors: missing
   image data, a broken zlib stream) must succeed;
4. other formats (TIFF, BMP, PGM) are decoded by OpenCV after the header check.

:func:`decode_gray_region` decodes only the part of a JPEG a crop samples, with
libjpeg-turbo's ``jpeg_crop_scanline`` and ``jpeg_skip_scanlines`` through the small C
extension ``paidvit.data._jpeg_region`` (built at install time against the system's
libjpeg-turbo; no Python binding exposes these calls). Its pixels are the whole
decode's. Every row up to the region's last is read as strictly as in a whole decode
(rows above it are entropy-decoded, every libjpeg warning is an error); rows below it
cannot change its pixels and are not read, so damage wholly below a crop is not
reported there (``paidvit data check`` decodes whole files). Where the extension could
not be built, :data:`REGION_DECODING` is False and the whole image is decoded instead.
"""

from __future__ import annotations

import io
import math
import struct
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import simplejpeg
from PIL import Image, UnidentifiedImageError

from ..constants import MAX_IMAGE_PIXELS
from ..errors import UserError
from ..files import regular_file

try:
    from . import _jpeg_region
except ImportError:  # built without libjpeg-turbo's headers: whole decodes only
    _jpeg_region = None

REGION_DECODING: bool = _jpeg_region is not None
"""Whether :func:`decode_gray_region` decodes only the region (the C extension is built)."""

_REDUCED = {
    1: cv2.IMREAD_GRAYSCALE,
    2: cv2.IMREAD_REDUCED_GRAYSCALE_2,
    4: cv2.IMREAD_REDUCED_GRAYSCALE_4,
    8: cv2.IMREAD_REDUCED_GRAYSCALE_8,
}
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class ImageHeader:
    """What an image file's header says: Pillow's format name and ``(W, H)`` pixels."""

    format: str
    size: tuple[int, int]


def read_header(path: Path, data: bytes | None = None) -> ImageHeader:
    """The header of the image file ``path`` (or of its bytes ``data``, already read).

    Reads only the header's bytes. Raises :class:`UserError` if the file is missing, not
    a regular file (a FIFO would block), unreadable, or larger than
    :data:`~paidvit.constants.MAX_IMAGE_PIXELS`.
    """
    if data is None:
        regular_file(path, "image", missing="file missing")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path if data is None else io.BytesIO(data)) as im:
                header = ImageHeader(str(im.format), (int(im.size[0]), int(im.size[1])))
    except Image.DecompressionBombError as exc:
        raise UserError(f"{path}: image too large to decode ({exc})") from None
    except FileNotFoundError:
        raise UserError(f"{path}: file missing") from None
    except UnidentifiedImageError:
        raise UserError(f"{path}: unreadable image (not an image file, or an unknown "
                        "format)") from None  # fmt: skip
    except (OSError, SyntaxError, ValueError) as exc:
        raise UserError(f"{path}: unreadable image ({exc})") from None
    w, h = header.size
    if w < 1 or h < 1 or w * h > MAX_IMAGE_PIXELS:
        raise UserError(f"{path}: image header says {w}x{h} pixels; refusing to decode more "
                        f"than {MAX_IMAGE_PIXELS} (a decompression bomb?)")  # fmt: skip
    return header


def png_problem(data: bytes) -> str | None:
    """What is wrong with a PNG's chunk structure (a bad CRC, no IEND), or None."""
    pos = len(_PNG_SIGNATURE)
    while pos + 12 <= len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        end = pos + 12 + length
        if end > len(data):
            break
        (crc,) = struct.unpack(">I", data[end - 4 : end])
        if zlib.crc32(data[pos + 4 : end - 4]) != crc:
            return f"PNG chunk {kind.decode('latin-1')!r}: CRC error"
        if kind == b"IEND":
            return None
        pos = end
    return "truncated PNG (no IEND chunk)"


def _decode_jpeg(data: bytes, header: ImageHeader, reduction: int, path: Path) -> np.ndarray:
    w, h = header.size
    try:
        pixels = simplejpeg.decode_jpeg(
            data, colorspace="GRAY", strict=True,
            min_height=math.ceil(h / reduction), min_width=math.ceil(w / reduction),
        )  # fmt: skip
    except ValueError as exc:
        raise UserError(f"{path}: corrupt JPEG ({exc})") from None
    return pixels[..., 0]


def _read(path: Path) -> tuple[bytes, ImageHeader]:
    """The file's bytes and its checked header (PNG: its chunk structure too)."""
    regular_file(path, "image", missing="file missing")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise UserError(f"{path}: file missing") from None
    except OSError as exc:
        raise UserError(f"{path}: unreadable image ({exc.strerror or exc})") from None
    header = _jpeg_header(data) or read_header(path, data)
    if header.format == "PNG" and (problem := png_problem(data)) is not None:
        raise UserError(f"{path}: corrupt PNG ({problem})")
    return data, header


def _jpeg_header(data: bytes) -> ImageHeader | None:
    """A JPEG's header from libjpeg-turbo's parser (a tenth of Pillow's time), or None
    (not a JPEG, a header libjpeg refuses, or more than ``MAX_IMAGE_PIXELS``: Pillow's
    :func:`read_header` then reads or refuses it with its message)."""
    if not data.startswith(b"\xff\xd8\xff"):
        return None
    try:
        h, w = simplejpeg.decode_jpeg_header(data)[:2]
    except ValueError:
        return None
    return ImageHeader("JPEG", (w, h)) if 0 < w * h <= MAX_IMAGE_PIXELS else None


def _cv2_decode(data: bytes, flags: int, header: ImageHeader, path: Path) -> np.ndarray:
    pixels = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    if pixels is None:
        raise UserError(f"{path}: corrupt {header.format} image (the decoder failed)")
    return pixels


def decode_gray(path: Path, reduction: int = 1) -> np.ndarray:
    """A grey ``uint8`` ``(ceil(H/r), ceil(W/r))`` decode of an image file, strictly.

    ``reduction`` r in 1, 2, 4, 8 (JPEG: libjpeg DCT scaling; others: OpenCV's reduced
    read). Raises :class:`UserError` naming the file for anything unreadable, damaged or
    too large.
    """
    data, header = _read(path)
    return _decode_gray(data, header, reduction, path)


def _decode_gray(data: bytes, header: ImageHeader, reduction: int, path: Path) -> np.ndarray:
    if header.format == "JPEG":
        return _decode_jpeg(data, header, reduction, path)
    return _cv2_decode(data, _REDUCED[reduction], header, path)


def decode_gray_region(
    path: Path, reduction: int, region: tuple[int, int, int, int]
) -> tuple[np.ndarray, tuple[int, int]]:
    """The part of :func:`decode_gray`'s ``1/reduction`` decode that covers ``region``.

    Args:
        region: ``(x0, y0, x1, y1)`` half-open, in pixels of the ``1/reduction`` image;
            clipped to that image.
    Returns:
        ``(pixels, (x, y))``: the decoded pixels and their top-left corner in the
        ``1/reduction`` image. A JPEG (with :data:`REGION_DECODING`) gives exactly the
        clipped region's rows and at least its columns (libjpeg starts them at an iMCU
        boundary); any other image, or a region that is empty after clipping or is the
        whole image, gives the whole decode at ``(0, 0)``. The pixels are those of
        :func:`decode_gray` either way.
    Raises :class:`UserError` naming the file, as :func:`decode_gray`.
    """
    data, header = _read(path)
    w, h = (math.ceil(n / reduction) for n in header.size)
    x0, y0 = max(region[0], 0), max(region[1], 0)
    x1, y1 = min(region[2], w), min(region[3], h)
    whole = x1 <= x0 or y1 <= y0 or (x1 - x0, y1 - y0) == (w, h)
    if header.format != "JPEG" or _jpeg_region is None or whole:
        return _decode_gray(data, header, reduction, path), (0, 0)
    try:
        raw, x, y, cw, ch = _jpeg_region.decode_gray_region(data, reduction, x0, y0, x1, y1)
    except ValueError as exc:
        raise UserError(f"{path}: corrupt JPEG ({exc})") from None
    return np.frombuffer(raw, np.uint8).reshape(ch, cw), (x, y)


def decode_any(path: Path) -> np.ndarray:
    """An image file as stored, strictly: a JPEG as grey ``uint8`` (libjpeg's luma, as
    :func:`decode_gray`), any other format as OpenCV's ``IMREAD_UNCHANGED`` array (grey or
    BGR[A], 8/16-bit or float)."""
    data, header = _read(path)
    if header.format == "JPEG":
        return _decode_jpeg(data, header, 1, path)
    return _cv2_decode(data, cv2.IMREAD_UNCHANGED, header, path)
