"""Crop cache for GPU hosts: each image's padded target region, decoded and resampled once.

``paidvit data cache ROOT --out CACHE`` writes, per split (folder name with ``/`` → ``_``)::

    CACHE/meta.json                 size, region factor, camera, splits
    CACHE/<split>/images.npy        uint8 (N, S, S)   the region around the target
    CACHE/<split>/masks.npy         uint8 (N, S, S/8) the mask over the region, bit-packed
    CACHE/<split>/thumbs.npy        uint8 (N, H/8, W/8) the whole image decoded at 1/8
    CACHE/<split>/index.json        per record: file name, label, region, mask hull

The region is a square centred on the target box, of side ``region × box side`` (default
2.5: room for the training pad and shift and for the SE(2) view's rotated crop), stored
at ``S`` pixels (default 512, about twice the 224 input). Training reads views from it
with the same targets as from the raw files; a view whose footprint leaves the region
falls back to the raw image, wide crops and FPM partners use the thumbnail (the same
1/8 decode the raw path uses). Arrays are ``.npy`` memory maps: no decoding at all when
training, at the cost of disk (about 0.3 MB per image at S = 512).
"""

from __future__ import annotations

import logging
import multiprocessing as mp
from contextlib import ExitStack
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..config_bounds import Interval
from ..errors import UserError
from ..files import (
    FolderLock,
    Manifest,
    atomic_path,
    check_output_dir,
    ensure_dir,
    preallocate,
    write_json,
)
from ..geometry import (
    crop_to_input_affine,
    crop_to_input_affine_np,
    resize_affine,
    speedplus_label_to_pose,
)
from .cache_files import ARRAY_NAMES, expected_shapes, open_arrays, read_index, read_meta
from .checks import SKIPPED_FILE, prepare_records
from .images import (
    MASK_THRESHOLD,
    ImageSource,
    mask_outline,
    read_gray,
    read_mask,
    reduction_for,
    warp,
)
from .sources import OpenedSample, RawSource, outline_of
from .speedplus import Camera, SampleRecord, SpeedPlusRoot, canonical_split, open_speedplus
from .views import Jitter, ViewGeometry, mask_outline_points, view_geometry

logger = logging.getLogger(__name__)

CACHE_VERSION = 1
SIZE_RANGE = Interval(16, 4096)
"""Valid ``size`` (stored region side, pixels)."""
REGION_RANGE = Interval(1.0, 20.0)
"""Valid ``region`` (the region's side over the box's longer side)."""
CACHE_FILES = ("images.npy", "masks.npy", "thumbs.npy", "index.json")
"""The files of one cached split."""
THUMB_REDUCTION = 8
"""The thumbnail is the whole image decoded at 1/8 (as the raw path decodes FPM partners)."""
_NO_JITTER = Jitter(1.0, (0.0, 0.0), False, 0.0)
_FULL = resize_affine(torch.tensor(1.0, dtype=torch.float64))
_THUMB_AFFINE = resize_affine(torch.tensor(1.0 / THUMB_REDUCTION, dtype=torch.float64))


def _with_arrays(entry: dict) -> dict:
    """An index entry with its hull ``(N, 2)`` and region ``(3,)`` as float64 arrays
    (converted once, not per sample)."""
    hull = None if entry["hull"] is None else np.asarray(entry["hull"], dtype=np.float64)
    return {**entry, "hull": hull, "region": np.asarray(entry["region"], dtype=np.float64)}


def _split_dir(split: str) -> str:
    return canonical_split(split).replace("/", "_")


def _camera_dict(camera: Camera) -> dict:
    return {"K": camera.K.tolist(), "dist": camera.dist.tolist(),
            "image_size": list(camera.image_size)}  # fmt: skip


def _label_pose(record: SampleRecord) -> tuple[Tensor, Tensor]:
    q = torch.tensor(record.q_wxyz, dtype=torch.float64)
    return speedplus_label_to_pose(q, torch.tensor(record.t_cam_obj_m, dtype=torch.float64))


def _cache_one(args: tuple[SampleRecord, Camera, int, float]) -> tuple:
    """Region pixels, packed mask, thumbnail and index entry of one record."""
    record, camera, size, factor = args
    R_cam_obj, t_cam_obj = _label_pose(record)
    mask = read_mask(record.mask_path) if record.mask_path is not None else None
    hull = mask_outline(mask) if mask is not None else None
    outline = outline_of(hull, record, R_cam_obj, t_cam_obj, camera)
    box = view_geometry(R_cam_obj, t_cam_obj, outline, _NO_JITTER, camera, False).box
    side = max(float(torch.maximum(box[2] - box[0], box[3] - box[1])) * factor, 1.0)
    region = [float(box[0] + box[2]) / 2, float(box[1] + box[3]) / 2, side]
    A = crop_to_input_affine(torch.tensor(region, dtype=torch.float64), size)
    image = warp(read_gray(record.image_path, reduction_for(side, size)), A, size)
    packed = np.zeros((size, (size + 7) // 8), np.uint8)
    if mask is not None:
        packed = np.packbits(warp(ImageSource(mask, _FULL), A, size) >= MASK_THRESHOLD, axis=-1)
    entry = {"filename": record.filename, "entry": record.entry, "q": list(record.q_wxyz),
             "t": list(record.t_cam_obj_m), "region": region, "has_mask": mask is not None,
             "hull": None if hull is None else hull.tolist()}  # fmt: skip
    return image, packed, read_gray(record.image_path, THUMB_REDUCTION).pixels, entry


def _open_array(stack: ExitStack, path: Path, shape: tuple[int, ...]) -> np.memmap:
    """A uint8 ``.npy`` memory map at a temporary path, its blocks allocated (a full disk is
    an error here, not a SIGBUS later); renamed to ``path`` when ``stack`` closes cleanly."""
    tmp = stack.enter_context(atomic_path(path))
    array = np.lib.format.open_memmap(tmp, "w+", np.uint8, shape)
    preallocate(tmp, path)
    return array


def _write_split(
    records: list[SampleRecord],
    camera: Camera,
    folder: Path,
    size: int,
    factor: float,
    workers: int,
) -> None:
    w, h = camera.image_size
    thumb_shape = (-(-h // THUMB_REDUCTION), -(-w // THUMB_REDUCTION))
    n = len(records)
    jobs = [(r, camera, size, factor) for r in records]
    index = []
    with ExitStack() as stack:
        images = _open_array(stack, folder / "images.npy", (n, size, size))
        masks = _open_array(stack, folder / "masks.npy", (n, size, (size + 7) // 8))
        thumbs = _open_array(stack, folder / "thumbs.npy", (n, *thumb_shape))
        pool = stack.enter_context(
            mp.get_context("spawn").Pool(workers) if workers > 1 else _InProcess()
        )
        for i, (image, packed, thumb, entry) in enumerate(pool.imap(_cache_one, jobs, 8)):
            images[i], masks[i] = image, packed
            thumbs[i, : thumb.shape[0], : thumb.shape[1]] = thumb
            index.append(entry)
        for array in (images, masks, thumbs):
            array.flush()
    write_json(folder / "index.json", index, indent=None)


class _InProcess:
    """A stand-in for a one-process pool."""

    def __enter__(self) -> _InProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def imap(self, fn, items, chunksize=1):  # noqa: ARG002 (same signature as Pool.imap)
        return map(fn, items)


def build_crop_cache(
    root: str | Path | SpeedPlusRoot,
    out: str | Path,
    *,
    splits: list[str] | None = None,
    size: int = 512,
    region: float = 2.5,
    workers: int = 1,
    skip_bad: bool = False,
) -> Path:
    """Write a crop cache of the given splits (default: all present) into ``out``.

    Args:
        size: side S of the stored region, pixels.
        region: the region's side as a multiple of the target box's longer side.
        workers: processes decoding images.
        skip_bad: leave out samples with problems (see :func:`prepare_records`) instead
            of refusing; what was left out is written to ``out/skipped_samples.json``.
    Returns:
        The cache folder.
    """
    opened = root if isinstance(root, SpeedPlusRoot) else open_speedplus(root)
    names = [canonical_split(s) for s in splits] if splits else opened.available_splits()
    if not SIZE_RANGE.contains(size):
        raise UserError(f"cache: --size must be {SIZE_RANGE.describe(True)}, got {size}")
    if not REGION_RANGE.contains(region):
        raise UserError(f"cache: --region must be {REGION_RANGE.describe(False)}, got {region}")
    out = check_output_dir(out)
    with FolderLock(out, "cache folder"):
        manifest = Manifest.claim(out, "cache", adopt=(out / "meta.json").is_file(),
                                  what="crop cache")  # fmt: skip
        manifest.add([SKIPPED_FILE, "meta.json"])
        (out / "meta.json").unlink(missing_ok=True)  # written last: a cut-short build is no cache
        counts = {}
        for split in names:
            records = prepare_records(opened, split, skip_bad=skip_bad, run_dir=out)
            logger.info("caching %s: %d images", split, len(records))
            d = _split_dir(split)
            manifest.add([f"{d}/{name}" for name in CACHE_FILES], dirs=[d])
            _write_split(records, opened.camera, ensure_dir(out / d), size, region, workers)
            counts[split] = len(records)
        meta = {"version": CACHE_VERSION, "root": str(opened.root), "size": size,
                "region": region, "thumb_reduction": THUMB_REDUCTION,
                "camera": _camera_dict(opened.camera), "splits": counts}  # fmt: skip
        write_json(out / "meta.json", meta)
    return out


def _covered(
    geom: ViewGeometry, out_size: int, region: np.ndarray, size: int, camera: Camera
) -> bool:
    """Whether the part of the view's footprint inside the image lies in the cached region
    ``(cx, cy, L)`` stored at ``size`` pixels, with one stored pixel of margin (a bounds
    check on the 4 corners, in plain floats: it runs for every view)."""
    (a, b, c), (d, e, f) = geom.image_to_input(out_size).tolist()
    det, s = a * e - b * d, out_size - 0.5
    xs, ys = [], []
    for u, v in ((-0.5 - c, -0.5 - f), (s - c, -0.5 - f), (-0.5 - c, s - f), (s - c, s - f)):
        xs.append((e * u - b * v) / det)  # the corner in full-image pixels
        ys.append((a * v - d * u) / det)
    w, h = camera.image_size
    x_lo, x_hi = max(min(xs), -0.5), min(max(xs), w - 0.5)
    y_lo, y_hi = max(min(ys), -0.5), min(max(ys), h - 0.5)
    if x_hi <= x_lo or y_hi <= y_lo:
        return True  # the view sees nothing of the image: zeros either way
    cx, cy, side = region.tolist()
    half = side / 2 - side / size
    return cx - half <= x_lo and x_hi <= cx + half and cy - half <= y_lo and y_hi <= cy + half


class CacheSource:
    """Samples read from a crop cache (see the module docstring); raw files as fallback.

    Raises :class:`UserError` when the cache was made for another camera, lacks a
    record, holds another label for it (a stale cache), or any of its files is malformed
    (:mod:`paidvit.data.cache_files`).
    """

    def __init__(
        self,
        folder: str | Path,
        records: list[SampleRecord],
        camera: Camera,
        reduced_decode: bool,
        mask_targets: bool = True,
        region_decode: bool = True,
    ) -> None:
        self.folder = Path(folder)
        meta = read_meta(self.folder, camera, CACHE_VERSION)
        self.size, self.region, self.camera = int(meta["size"]), float(meta["region"]), camera
        self.mask_targets = mask_targets
        self.raw = RawSource(camera, reduced_decode, region_decode=region_decode)
        self._arrays: dict[str, tuple[np.ndarray, ...]] = {}
        self._rows = self._lookup(records)  # checks every file it reads (cache_files)

    def _lookup(self, records: list[SampleRecord]) -> dict[tuple[str, int], tuple[str, dict, int]]:
        rows: dict[tuple[str, int], tuple[str, dict, int]] = {}
        indexes: dict[str, dict[str, tuple[dict, int]]] = {}
        for r in records:
            d = _split_dir(r.domain)
            if d not in indexes:
                path = self.folder / d / "index.json"
                if not path.is_file():
                    raise UserError(f"{self.folder}: no cached split {r.domain!r}")
                entries = read_index(path)
                shapes = expected_shapes(len(entries), self.size, self.camera.image_size,
                                         THUMB_REDUCTION)  # fmt: skip
                mapped = open_arrays(self.folder / d, shapes)
                self._arrays[d] = tuple(a.view(np.ndarray) for a in mapped)  # cheaper rows
                indexes[d] = {e["filename"]: (e, i) for i, e in enumerate(entries)}
            hit = indexes[d].get(r.filename)
            if hit is None:
                raise UserError(f"{self.folder}: {r.domain}/{r.filename} is not in the cache")
            if hit[0]["q"] != list(r.q_wxyz) or hit[0]["t"] != list(r.t_cam_obj_m):
                raise UserError(f"{self.folder}: {r.domain}/{r.filename}: cached label differs "
                                "from the label file (stale cache; rebuild it)")  # fmt: skip
            rows[r.key] = (d, _with_arrays(hit[0]), hit[1])
        return rows

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_arrays": {}}  # memory maps are reopened in each worker

    def _split_arrays(self, d: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if d not in self._arrays:  # reopened in a worker: checked once in __init__
            self._arrays[d] = tuple(
                np.load(self.folder / d / f"{name}.npy", mmap_mode="r", allow_pickle=False)
                .view(np.ndarray) for name in ARRAY_NAMES
            )  # fmt: skip
        return self._arrays[d]

    def open(self, record: SampleRecord, R_cam_obj: Tensor, t_cam_obj: Tensor) -> OpenedSample:
        d, entry, row = self._rows[record.key]
        images, masks, thumbs = self._split_arrays(d)
        hull, region = entry["hull"], entry["region"]
        outline = (mask_outline_points(hull) if hull is not None
                   else outline_of(None, record, R_cam_obj, t_cam_obj, self.camera))  # fmt: skip
        region_affine = torch.from_numpy(crop_to_input_affine_np(region, self.size))
        mask = None
        if entry["has_mask"] and self.mask_targets:
            bits = np.unpackbits(masks[row], axis=-1, count=self.size)
            mask = ImageSource(np.multiply(bits, 255, out=bits), region_affine)
        thumb = ImageSource(np.asarray(thumbs[row]), _THUMB_AFFINE)
        cached = ImageSource(np.asarray(images[row]), region_affine)

        def sources(geoms: list[ViewGeometry], out_size: int) -> list[ImageSource]:
            out = []
            for g in geoms:
                side = float(g.crop[2])
                if side >= THUMB_REDUCTION * out_size and side > region[2]:
                    out.append(thumb)
                elif _covered(g, out_size, region, self.size, self.camera):
                    out.append(cached)
                else:
                    logger.debug("%s: view leaves the cached region; raw decode", record.filename)
                    out.append(self.raw.decode(record, [g], out_size))
            return out

        return OpenedSample(outline, mask, sources)

    def partner(self, record: SampleRecord) -> np.ndarray:
        d, _, row = self._rows[record.key]
        return np.asarray(self._split_arrays(d)[2][row])
