"""The mask index of a split: every mask's box, convex hull and run-length code.

Decoding a 1920×1200 PNG mask costs more than everything else a worker does for a
sample (≈ 9 ms on one core for a 4 KB file that inflates to 2.3 MB), yet a crop needs
only the mask's outline and a mask target only the pixels inside its box. The index
stores, per mask (binarised at :data:`~paidvit.data.images.MASK_THRESHOLD`):

* ``bbox`` ``(x0, y0, w, h)`` of the foreground (``w = 0``: empty mask);
* the convex hull of the foreground pixel centres (exactly
  :func:`~paidvit.data.images.mask_outline`, whose extremes bound the mask in any frame);
* the foreground inside the box as alternating background/foreground run lengths in
  row-major order, from which :meth:`MaskIndex.mask` rebuilds the box exactly.

Layout: a folder ``<split>.mask-index`` (``synthetic/train.mask-index``,
``lightbox/test.mask-index``, …) holding ``index.json`` (version, per mask its file
name, size and modification time; each array's size, modification time and inode as
written) and the arrays ``bbox.npy``, ``hull_start.npy``,
``hull.npy``, ``runs_start.npy``, ``runs.npy`` (read as memory maps). It lives beside the
label file when written by ``paidvit data check ROOT --write-index``; training builds
it when missing or stale into the user cache (``$XDG_CACHE_HOME/paidvit/mask-index``,
default ``~/.cache``) and never writes into the dataset. An entry whose mask file changed
size or modification time is stale; the dataset then decodes that PNG.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..errors import UserError
from ..files import OutputError, atomic_output, ensure_dir, remove_temp_files, write_json
from .images import ImageSource, mask_outline, read_mask
from .speedplus import SampleRecord, SpeedPlusRoot, canonical_split

logger = logging.getLogger(__name__)

INDEX_VERSION = 2
INDEX_SUFFIX = ".mask-index"
_ARRAYS = ("bbox", "hull_start", "hull", "runs_start", "runs")
_FULL = torch.eye(2, 3, dtype=torch.float64)


@dataclass(frozen=True)
class MaskEntry:
    """One mask from the index.

    Attributes:
        bbox: ``(x0, y0, w, h)`` of the foreground, pixels (``w = 0``: empty).
        hull: ``(N, 2)`` float64 convex hull of the foreground pixel centres, or None.
        runs: alternating background/foreground run lengths over the box, row-major.
    """

    bbox: tuple[int, int, int, int]
    hull: np.ndarray | None
    runs: np.ndarray

    def corners(self) -> np.ndarray | None:
        """The 4 corners ``(4, 2)`` of the bounding rectangle (``mask_outline(hull=False)``)."""
        x0, y0, w, h = self.bbox
        if w == 0:
            return None
        x1, y1 = x0 + w - 1, y0 + h - 1
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)

    def box_source(self) -> ImageSource:
        """The binarised mask (0/255) inside its box, placed in full-image pixels (one
        background pixel for an empty mask)."""
        x0, y0, w, h = self.bbox
        if w == 0:
            return ImageSource(np.zeros((1, 1), np.uint8), _FULL)
        values = np.zeros(len(self.runs), dtype=np.uint8)
        values[1::2] = 255
        pixels = np.repeat(values, self.runs).reshape(h, w)
        shift = torch.tensor([[1.0, 0.0, -x0], [0.0, 1.0, -y0]], dtype=torch.float64)
        return ImageSource(pixels, shift)


def encode_mask(mask: np.ndarray) -> tuple[tuple[int, int, int, int], np.ndarray, np.ndarray]:
    """``(bbox, hull (N, 2) int32, runs (R,) uint32)`` of a binarised ``(H, W)`` mask."""
    hull = mask_outline(mask)
    if hull is None:
        return (0, 0, 0, 0), np.zeros((0, 2), np.int32), np.zeros(0, np.uint32)
    x0, y0 = hull.min(0).astype(int)
    x1, y1 = hull.max(0).astype(int)
    flat = mask[y0 : y1 + 1, x0 : x1 + 1].ravel() > 0
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    runs = np.diff(np.concatenate(([0], change, [flat.size])))
    if flat[0]:
        runs = np.concatenate(([0], runs))  # the code starts with a background run
    bbox = (int(x0), int(y0), int(x1 - x0 + 1), int(y1 - y0 + 1))
    return bbox, hull.astype(np.int32), runs.astype(np.uint32)


def file_stamp(path: Path) -> tuple[int, int]:
    """``(size, mtime_ns)`` of an indexed source file (a change makes its entry stale)."""
    st = path.stat()
    return st.st_size, st.st_mtime_ns


class MaskIndex:
    """A split's mask index, opened (arrays memory-mapped). ``entry(path)`` → the mask's
    :class:`MaskEntry`, or None when the file is not in the index."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        meta = json.loads((self.folder / "index.json").read_text())
        if meta.get("version") != INDEX_VERSION:
            raise ValueError(f"{self.folder}: mask index version {meta.get('version')}")
        for name in _ARRAYS:
            if file_id(self.folder / f"{name}.npy") != tuple(meta["arrays"][name]):
                raise ValueError(f"{name}.npy is not the one index.json was written with")
        self.files: list[str] = meta["files"]
        self.stamps = list(zip(meta["size"], meta["mtime_ns"], strict=True))
        self._row = {name: i for i, name in enumerate(self.files)}
        self._arrays: dict[str, np.ndarray] = {}

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_arrays": {}}  # memory maps are reopened in each worker

    def _array(self, name: str) -> np.ndarray:
        if name not in self._arrays:
            mapped = np.load(self.folder / f"{name}.npy", mmap_mode="r")
            self._arrays[name] = mapped.view(np.ndarray)  # slices without memmap's overhead
        return self._arrays[name]

    def entry(self, mask_path: Path) -> MaskEntry | None:
        row = self._row.get(mask_path.name)
        if row is None:
            return None
        h0, h1 = self._array("hull_start")[row : row + 2]
        r0, r1 = self._array("runs_start")[row : row + 2]
        x0, y0, w, h = (int(v) for v in self._array("bbox")[row])
        hull = np.asarray(self._array("hull")[h0:h1], dtype=np.float64) if w else None
        return MaskEntry((x0, y0, w, h), hull, np.asarray(self._array("runs")[r0:r1]))

    def stale(self, records: list[SampleRecord]) -> list[SampleRecord]:
        """The records with a mask that is missing here or changed since it was indexed."""
        out = []
        for r in records:
            if r.mask_path is None:
                continue
            row = self._row.get(r.mask_path.name)
            if row is None or tuple(self.stamps[row]) != file_stamp(r.mask_path):
                out.append(r)
        return out


def index_folder_in_root(root: SpeedPlusRoot, split: str, suffix: str = INDEX_SUFFIX) -> Path:
    """``ROOT/<domain>/<label stem><suffix>`` (what ``data check --write-index`` writes)."""
    label = root.label_file(split)
    return label.with_name(label.stem + suffix)


def index_folder_in_cache(root: SpeedPlusRoot, split: str, suffix: str = INDEX_SUFFIX) -> Path:
    """The index folder of a split in the user cache (keyed by the root's absolute path):
    ``$XDG_CACHE_HOME/paidvit/<suffix without its dot>/<hash>/<split><suffix>``."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    key = hashlib.sha256(str(root.root.resolve()).encode()).hexdigest()[:16]
    name = canonical_split(split).replace("/", "_") + suffix
    return base / "paidvit" / suffix.lstrip(".") / key / name


def _encode_one(record: SampleRecord) -> tuple[str, tuple[int, int], tuple] | str:
    """The index entry of a record's mask, or the one-line error of a damaged mask."""
    try:
        stamp = file_stamp(record.mask_path)
        return record.mask_path.name, stamp, encode_mask(read_mask(record.mask_path))
    except (UserError, OSError) as exc:
        return str(exc)


def write_mask_index(
    records: list[SampleRecord], folder: Path, workers: int = 4, progress: bool | None = None
) -> Path:
    """Decode the masks of ``records`` once and write their index to ``folder``: every file
    atomically, ``index.json`` last with each array's size, modification time and inode (an
    index whose arrays a later, interrupted write replaced is refused when opened and
    rebuilt). Returns ``folder``.

    A mask that cannot be decoded is left out with a warning: the dataset decodes it again
    when it loads the sample, and refuses it there as without an index. ``progress``: a
    progress bar (None: on a terminal only).
    """
    with_masks = [r for r in records if r.mask_path is not None]
    bar = {"desc": f"mask index {folder.name}", "unit": "mask", "leave": False,
           "disable": None if progress is None else not progress}  # fmt: skip
    with ThreadPoolExecutor(max(1, workers)) as pool:  # OpenCV decodes without the GIL
        results = list(tqdm(pool.map(_encode_one, with_masks), total=len(with_masks), **bar))
    failed = [r for r in results if isinstance(r, str)]
    if failed:
        logger.warning(
            "mask index %s: %d mask(s) left out, e.g. %s", folder, len(failed), failed[0]
        )
    encoded = [r for r in results if not isinstance(r, str)]
    hulls = [e[2][1] for e in encoded]
    runs = [e[2][2] for e in encoded]
    arrays = {
        "bbox": np.asarray([e[2][0] for e in encoded], dtype=np.int32).reshape(-1, 4),
        "hull_start": np.cumsum([0, *(len(h) for h in hulls)], dtype=np.int64),
        "hull": np.concatenate([np.zeros((0, 2), np.int32), *hulls]),
        "runs_start": np.cumsum([0, *(len(r) for r in runs)], dtype=np.int64),
        "runs": np.concatenate([np.zeros(0, np.uint32), *runs]),
    }
    meta = {"version": INDEX_VERSION, "files": [e[0] for e in encoded],
            "size": [e[1][0] for e in encoded], "mtime_ns": [e[1][1] for e in encoded]}  # fmt: skip
    remove_temp_files(ensure_dir(folder))  # left by a writer that was killed
    meta["arrays"] = {name: _save_array(folder / f"{name}.npy", arrays[name]) for name in _ARRAYS}
    write_json(folder / "index.json", meta, indent=None)
    return folder


def file_id(path: Path) -> tuple[int, int, int]:
    """``(size, mtime_ns, inode)``: every atomic rewrite is a new inode, even within one
    tick of the file system's clock (same size and modification time)."""
    st = path.stat()
    return st.st_size, st.st_mtime_ns, st.st_ino


def _save_array(path: Path, array: np.ndarray) -> tuple[int, int, int]:
    """Write one ``.npy`` atomically; its :func:`file_id` as written."""
    with atomic_output(path) as f:
        np.lib.format.write_array(f, array)
    return file_id(path)


def open_mask_indexes(root: SpeedPlusRoot, split: str) -> list[MaskIndex]:
    """The split's readable indexes: the one in the root first, then the user cache's."""
    out = []
    for folder in (index_folder_in_root(root, split), index_folder_in_cache(root, split)):
        if (folder / "index.json").is_file():
            try:
                out.append(MaskIndex(folder))
            except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
                logger.warning("%s: unusable mask index (%s); ignoring it", folder, exc)
    return out


def ensure_mask_index(
    root: SpeedPlusRoot, split: str, records: list[SampleRecord], workers: int = 4
) -> MaskIndex | None:
    """An index that is up to date for ``records``, built into the user cache when neither
    the root's nor the cache's is.

    None when the records have no masks or the cache cannot be written (the dataset then
    decodes the PNGs; a warning says why).
    """
    if not any(r.mask_path is not None for r in records):
        return None
    for index in open_mask_indexes(root, split):
        if not index.stale(records):
            return index
    folder = index_folder_in_cache(root, split)
    logger.info("mask index of %s: indexing %d masks into %s", split, len(records), folder)
    try:
        return MaskIndex(write_mask_index(records, folder, workers))
    except (OSError, OutputError) as exc:
        logger.warning("mask index of %s not written (%s): masks are decoded from PNG", split, exc)
        return None
