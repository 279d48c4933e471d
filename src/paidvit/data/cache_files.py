"""Reading a crop cache's files defensively: every malformation is one line naming the file.

A cache is data on disk that may be torn (a killed or full-disk write), edited, stale or
hostile. Before training reads from it: ``meta.json`` and each ``index.json`` must be
well-formed JSON of the expected shape, and each array a uint8 ``.npy`` of exactly the
shape the meta and index imply, whole on disk (a truncated memory map would die of
SIGBUS mid-training). Arrays are opened with ``allow_pickle=False``: an object array is
refused, never unpickled.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UserError
from ..files import read_json
from .speedplus import Camera

ARRAY_NAMES = ("images", "masks", "thumbs")
_ENTRY_FIELDS: dict[str, tuple[type, ...]] = {
    "filename": (str,), "entry": (int,), "q": (list,), "t": (list,), "region": (list,),
    "has_mask": (bool,), "hull": (list, type(None)),
}  # fmt: skip
_LENGTHS = {"q": 4, "t": 3, "region": 3}


def _numbers(value: object, n: int | None = None) -> bool:
    return (
        isinstance(value, list)
        and (n is None or len(value) == n)
        and all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
    )


def read_meta(folder: Path, camera: Camera, version: int) -> dict[str, Any]:
    """``meta.json`` of a cache made for ``camera``; :class:`UserError` otherwise."""
    path = folder / "meta.json"
    if not path.is_file():
        raise UserError(f"{path}: not a crop cache (run `paidvit data cache`)")
    meta = read_json(path, "cache meta file")
    if not isinstance(meta, dict):
        raise UserError(f"{path}: not a crop cache meta file (expected a JSON object)")
    if meta.get("version") != version:
        raise UserError(f"{path}: cache version {meta.get('version')!r}, expected {version}; "
                        "rebuild it")  # fmt: skip
    cam = meta.get("camera")
    size, region = meta.get("size"), meta.get("region")
    well_formed = (
        isinstance(size, int) and not isinstance(size, bool) and 16 <= size <= 1 << 14
        and _numbers([region]) and math.isfinite(region) and region >= 1
        and isinstance(cam, dict) and isinstance(cam.get("K"), list) and len(cam["K"]) == 3
        and all(_numbers(row, 3) for row in cam["K"]) and _numbers(cam.get("image_size"), 2)
    )  # fmt: skip
    if not well_formed:
        raise UserError(f"{path}: malformed cache meta file (size, region or camera); rebuild it")
    if (
        not np.allclose(np.asarray(cam["K"]), camera.K.numpy(), rtol=1e-9)
        or tuple(cam["image_size"]) != camera.image_size
    ):
        raise UserError(f"{path}: the cache was made with another camera.json")
    return meta


def _entry_problem(entry: object) -> str | None:
    if not isinstance(entry, dict):
        return "not a JSON object"
    for name, types in _ENTRY_FIELDS.items():
        value = entry.get(name)
        if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
            return f"field {name!r} missing or of the wrong type"
        if name in _LENGTHS and not _numbers(entry[name], _LENGTHS[name]):
            return f"field {name!r} must hold {_LENGTHS[name]} numbers"
    hull = entry["hull"]
    if hull is not None and not (hull and all(_numbers(p, 2) for p in hull)):
        return "field 'hull' must be null or a list of [x, y] points"
    return None


def read_index(path: Path) -> list[dict[str, Any]]:
    """One split's ``index.json``: a list of well-formed entries; :class:`UserError` otherwise."""
    entries = read_json(path, "cache index")
    if not isinstance(entries, list):
        raise UserError(f"{path}: malformed cache index (expected a JSON list); rebuild it")
    for i, entry in enumerate(entries):
        problem = _entry_problem(entry)
        if problem:
            raise UserError(f"{path}: entry {i}: {problem}; rebuild the cache")
    return entries


def expected_shapes(n: int, size: int, image_size: tuple[int, int], reduction: int) -> dict:
    """The shape of each array of a split of ``n`` records."""
    w, h = image_size
    return {
        "images": (n, size, size),
        "masks": (n, size, (size + 7) // 8),
        "thumbs": (n, -(-h // reduction), -(-w // reduction)),
    }


def open_arrays(folder: Path, shapes: dict[str, tuple[int, ...]]) -> tuple[np.ndarray, ...]:
    """The split's arrays as read-only memory maps, each checked against ``shapes``."""
    arrays = []
    for name in ARRAY_NAMES:
        path = folder / f"{name}.npy"
        if not path.is_file():
            raise UserError(f"{path}: missing from the cache; rebuild it")
        try:
            array = np.load(path, mmap_mode="r", allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise UserError(f"{path}: not a readable cache array ({first}); rebuild it") from None
        if not isinstance(array, np.ndarray) or array.dtype != np.uint8:
            raise UserError(
                f"{path}: cache arrays must be uint8, got {getattr(array, 'dtype', '?')}"
            )
        if array.shape != shapes[name]:
            raise UserError(f"{path}: shape {array.shape}, expected {shapes[name]} from the "
                            "meta and index files; rebuild the cache")  # fmt: skip
        arrays.append(array)
    return tuple(arrays)
