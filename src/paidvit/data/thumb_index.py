"""The thumbnail index of a split: every image decoded once at 1/8 scale, for FPM partners.

FPM mixes in the low frequencies of another training image, decoded whole at
:data:`~paidvit.data.fpm.PARTNER_REDUCTION` (1/8): from raw JPEGs that is a second
decode per sample (≈ 1.3 ms of a G3 sample's ≈ 6 on one core, most of it libjpeg's
entropy decoding of the whole file, whatever the scale). The index stores those
thumbnails — the very pixels :func:`~paidvit.data.images.read_gray` decodes — so a
worker reads the partner from a memory map instead. A crop cache holds its own
thumbnails; the index serves training from raw images.

Layout: a folder ``<split>.thumbs`` (``synthetic/train.thumbs``) holding ``thumbs.npy``
``(N, ceil(H/8), ceil(W/8))`` uint8 (read as a memory map) and ``index.json`` (version,
the thumbnail shape, per row its image's file name — null for an image left out — size
and modification time, and
``thumbs.npy``'s size, modification time and inode as written): ≈ 36 KB per
1920×1200 image, 1.7 GB for SPEED+'s 47 966 synthetic training images. It lives beside
the label file when written by ``paidvit data check ROOT --write-thumbs``; training
(``data.thumb_index``) builds it when missing or stale into the user cache
(``$XDG_CACHE_HOME/paidvit/thumbs``) and never writes into the dataset. An entry whose
image changed size or modification time is stale; the dataset then decodes that JPEG.
"""

from __future__ import annotations

import json
import logging
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ..errors import UserError
from ..files import OutputError, atomic_path, ensure_dir, preallocate, remove_temp_files, write_json
from .fpm import PARTNER_REDUCTION
from .images import read_gray
from .mask_index import file_id, file_stamp, index_folder_in_cache, index_folder_in_root
from .speedplus import SampleRecord, SpeedPlusRoot

logger = logging.getLogger(__name__)

THUMBS_VERSION = 1
THUMBS_SUFFIX = ".thumbs"


def thumb_shape(image_size: tuple[int, int]) -> tuple[int, int]:
    """``(h, w)`` of the 1/8 decode of a ``(W, H)`` image (libjpeg rounds up)."""
    w, h = image_size
    return -(-h // PARTNER_REDUCTION), -(-w // PARTNER_REDUCTION)


class ThumbIndex:
    """A split's thumbnail index, opened (``thumbs.npy`` memory-mapped).

    Raises :class:`ValueError` (one line) for an index of another version, a malformed
    ``index.json`` or a ``thumbs.npy`` that is not the one it was written with.
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        try:
            meta = json.loads((self.folder / "index.json").read_text())
            if meta.get("version") != THUMBS_VERSION:
                raise ValueError(f"thumbnail index version {meta.get('version')}")
            if file_id(self.folder / "thumbs.npy") != tuple(meta["array"]):
                raise ValueError("thumbs.npy is not the one index.json was written with")
            self.shape = tuple(int(v) for v in meta["shape"])
            self.files: list[str | None] = list(meta["files"])  # None: a row left out
            self.stamps = [tuple(s) for s in zip(meta["size"], meta["mtime_ns"], strict=True)]
        except (KeyError, TypeError, json.JSONDecodeError) as exc:
            raise ValueError(f"malformed index.json ({type(exc).__name__}: {exc})") from None
        self._row = {name: i for i, name in enumerate(self.files) if name is not None}
        self._thumbs: np.ndarray | None = None

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_thumbs": None}  # the memory map is reopened in each worker

    def thumb(self, image_path: Path) -> np.ndarray | None:
        """The image's 1/8 thumbnail ``(h, w)`` uint8, or None when it is not in the index."""
        row = self._row.get(image_path.name)
        if row is None:
            return None
        if self._thumbs is None:
            mapped = np.load(self.folder / "thumbs.npy", mmap_mode="r")
            self._thumbs = mapped.view(np.ndarray)  # rows without memmap's overhead
        return np.asarray(self._thumbs[row])

    def stale(self, records: list[SampleRecord]) -> list[SampleRecord]:
        """The records whose image is missing here or changed since it was indexed."""
        out = []
        for r in records:
            row = self._row.get(r.image_path.name)
            if row is None or self.stamps[row] != file_stamp(r.image_path):
                out.append(r)
        return out


def _decode_one(
    record: SampleRecord, shape: tuple[int, int]
) -> tuple[tuple[int, int], np.ndarray] | str:
    """The image's stamp and thumbnail, or why it is left out (one line)."""
    try:
        stamp = file_stamp(record.image_path)
        thumb = read_gray(record.image_path, PARTNER_REDUCTION).pixels
    except (UserError, OSError) as exc:
        return str(exc)
    if thumb.shape != shape:
        return f"{record.image_path}: a {thumb.shape} thumbnail, not the camera's {shape}"
    return stamp, thumb


def write_thumb_index(
    records: list[SampleRecord],
    folder: Path,
    image_size: tuple[int, int],
    workers: int = 4,
    progress: bool | None = None,
) -> Path:
    """Decode the images of ``records`` at 1/8 once and write their index to ``folder``:
    ``thumbs.npy`` atomically, then ``index.json`` with its size, modification time and
    inode. Returns ``folder``.

    ``image_size`` ``(W, H)``: the camera's; an image that decodes to another shape, or
    cannot be decoded, is left out with a warning (the dataset decodes it when it is a
    partner, and refuses a damaged one there). ``progress``: a bar (None: on a terminal).
    """
    shape = thumb_shape(image_size)
    bar = {"desc": f"thumbnails {folder.name}", "unit": "image", "leave": False,
           "total": len(records),
           "disable": None if progress is None else not progress}  # fmt: skip
    remove_temp_files(ensure_dir(folder))  # left by a writer that was killed
    names: list[str | None] = []  # None: a row left out (zeros)
    stamps, left_out = [], []
    with atomic_path(folder / "thumbs.npy") as tmp:
        thumbs = np.lib.format.open_memmap(tmp, "w+", np.uint8, (len(records), *shape))
        preallocate(tmp, folder / "thumbs.npy")
        with ThreadPoolExecutor(max(1, workers)) as pool:  # libjpeg decodes without the GIL
            jobs = pool.map(partial(_decode_one, shape=shape), records)
            for i, (record, result) in enumerate(zip(records, tqdm(jobs, **bar), strict=True)):
                if isinstance(result, str):
                    left_out.append(result)
                    names.append(None)
                    stamps.append((0, 0))
                    continue
                thumbs[i] = result[1]
                names.append(record.image_path.name)
                stamps.append(result[0])
        thumbs.flush()
        del thumbs
    if left_out:
        logger.warning("thumbnail index %s: %d image(s) left out, e.g. %s", folder,
                       len(left_out), left_out[0])  # fmt: skip
    meta = {"version": THUMBS_VERSION, "shape": list(shape), "files": names,
            "size": [s[0] for s in stamps], "mtime_ns": [s[1] for s in stamps],
            "array": list(file_id(folder / "thumbs.npy"))}  # fmt: skip
    write_json(folder / "index.json", meta, indent=None)
    return folder


def open_thumb_indexes(root: SpeedPlusRoot, split: str) -> list[ThumbIndex]:
    """The split's readable thumbnail indexes: the root's first, then the user cache's
    (an unreadable one is ignored with a one-line warning)."""
    out = []
    for folder in (thumb_folder_in_root(root, split), thumb_folder_in_cache(root, split)):
        if (folder / "index.json").is_file():
            try:
                out.append(ThumbIndex(folder))
            except (OSError, ValueError) as exc:
                logger.warning("%s: unusable thumbnail index (%s); ignoring it", folder, exc)
    return out


def thumb_folder_in_root(root: SpeedPlusRoot, split: str) -> Path:
    """``ROOT/<domain>/<label stem>.thumbs`` (what ``data check --write-thumbs`` writes)."""
    return index_folder_in_root(root, split, THUMBS_SUFFIX)


def thumb_folder_in_cache(root: SpeedPlusRoot, split: str) -> Path:
    """The split's thumbnail index in the user cache (``$XDG_CACHE_HOME/paidvit/thumbs/…``)."""
    return index_folder_in_cache(root, split, THUMBS_SUFFIX)


def ensure_thumb_index(
    root: SpeedPlusRoot, split: str, records: list[SampleRecord], workers: int = 4
) -> ThumbIndex | None:
    """An index that is up to date for ``records``, built into the user cache when neither
    the root's nor the cache's is. None when it cannot be written (the dataset then
    decodes the partner JPEGs; a warning says why)."""
    if not records:
        return None
    for index in open_thumb_indexes(root, split):
        if not index.stale(records):
            return index
    folder = thumb_folder_in_cache(root, split)
    size_gb = len(records) * np.prod(thumb_shape(root.camera.image_size)) / 1e9
    logger.info("thumbnail index of %s: decoding %d images at 1/8 into %s (%.2f GB)",
                split, len(records), folder, size_gb)  # fmt: skip
    try:
        return ThumbIndex(write_thumb_index(records, folder, root.camera.image_size, workers))
    except (OSError, OutputError) as exc:
        logger.warning("thumbnail index of %s not written (%s): FPM partners are decoded "
                       "from the images", split, exc)  # fmt: skip
        return None
