"""Reading a SPEED+ root: the camera, the label files and where images and masks are.

Layout (docs/conventions.md §3)::

    ROOT/camera.json
    ROOT/synthetic/{images/, train.json, validation.json, [masks/]}
    ROOT/lightbox/{images/, test.json, [masks/]}
    ROOT/sunlamp/{images/, test.json, [masks/]}

``camera.json`` may spell the intrinsics ``cameraMatrix``/``distCoeffs`` or
``K``/``dist_coeffs``; label entries may use ``q_vbs2tango_true``/``r_Vo2To_vbs_true``
(SPEED+) or ``q_vbs2tango``/``r_Vo2To_vbs`` (SPEED). A mask is ``masks/<stem>.png`` or
``masks/<image file name>``. A file name that leads outside the root (absolute, ``..``;
symlinks are checked by :func:`paidvit.data.check_dataset`) is a bad entry unless the
user opts in (docs/reliability.md). Reading parses types only; the value checks (unit
quaternion, z > 0, readable images, ...) are :func:`paidvit.data.check_dataset`'s.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

from ..constants import MAX_IMAGE_SIDE_PX, SPLIT_ALIASES
from ..errors import UserError
from ..files import escaping_name, outside_root_allowed, read_json
from ..files.paths import OPT_IN_HINT

SPLITS: dict[str, tuple[str, str]] = {
    "synthetic/train": ("synthetic", "train.json"),
    "synthetic/validation": ("synthetic", "validation.json"),
    "lightbox": ("lightbox", "test.json"),
    "sunlamp": ("sunlamp", "test.json"),
}
"""Split name → (domain folder, label file)."""

_CAMERA_KEYS = (("cameraMatrix", "distCoeffs"), ("K", "dist_coeffs"))
_LABEL_KEYS = (("q_vbs2tango_true", "r_Vo2To_vbs_true"), ("q_vbs2tango", "r_Vo2To_vbs"))


@dataclass(frozen=True)
class Camera:
    """The SPEED+ camera.

    Attributes:
        K: ``(3, 3)`` float64 intrinsics, pixels.
        dist: ``(5,)`` float64 OpenCV distortion ``(k1, k2, p1, p2, k3)``.
        image_size: ``(W, H)`` pixels.
    """

    K: Tensor
    dist: Tensor
    image_size: tuple[int, int]


@dataclass(frozen=True)
class SampleRecord:
    """One labelled image of a split.

    Attributes:
        domain: the split name, e.g. ``"synthetic/train"`` or ``"lightbox"``.
        filename: the image file name as in the label file.
        image_path: where the image is (it may be missing; see ``check_dataset``).
        mask_path: the mask file, or None when the domain has none for this image.
        q_wxyz: the label quaternion as stored (scalar first, not renormalised).
        t_cam_obj_m: the label translation ``t_cam_obj``, metres.
        entry: the index of the entry in the label file (for messages and skipping).
    """

    domain: str
    filename: str
    image_path: Path
    mask_path: Path | None
    q_wxyz: tuple[float, float, float, float]
    t_cam_obj_m: tuple[float, float, float]
    entry: int = 0

    @property
    def key(self) -> tuple[str, int]:
        """``(domain, entry)``: unique within a root even where file names repeat."""
        return self.domain, self.entry


@dataclass(frozen=True)
class EntryProblem:
    """A label entry that could not be parsed (file, entry index or None, message)."""

    file: Path
    entry: int | None
    filename: str | None
    message: str


def _read_json(path: Path) -> object:
    return read_json(path, "label file" if path.name != "camera.json" else "camera file")


def _numbers(value: object, n: int, what: str) -> tuple[float, ...]:
    if not isinstance(value, list | tuple) or len(value) != n:
        raise ValueError(f"{what} must be a list of {n} numbers")
    try:
        return tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a list of {n} numbers") from None


def _image_side(data: dict, key: str, path: Path) -> int:
    value = data.get(key)
    if value is None:
        raise UserError(f"{path}: missing key {key!r}")
    integral = isinstance(value, int) or (isinstance(value, float) and value.is_integer())
    if isinstance(value, bool) or not integral or not 0 < value <= MAX_IMAGE_SIDE_PX:
        raise UserError(f"{path}: {key!r} must be a whole number of pixels in "
                        f"1..{MAX_IMAGE_SIDE_PX}, got {value!r}")  # fmt: skip
    return int(value)


def _matrix_problem(K: torch.Tensor, size: tuple[int, int]) -> str | None:
    """What makes ``K`` unusable as the pinhole matrix of a ``size`` image, or None."""
    if K.shape != (3, 3) or not torch.isfinite(K).all():
        return "must be a finite 3x3 matrix"
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        return f"needs focal lengths fx, fy > 0, got {K[0, 0].item():g}, {K[1, 1].item():g}"
    if K[0, 1] != 0 or K[1, 0] != 0 or K[2].tolist() != [0.0, 0.0, 1.0]:
        return f"must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}"
    cx, cy = K[0, 2].item(), K[1, 2].item()
    if not (0 <= cx <= size[0] and 0 <= cy <= size[1]):
        return f"puts the principal point ({cx:g}, {cy:g}) outside the {size[0]}x{size[1]} image"
    return None


def read_camera(path: str | Path) -> Camera:
    """Read ``camera.json`` (either key spelling) and check that it is a usable camera:
    ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` finite with fx, fy > 0 and the principal
    point inside the image, 5 finite distortion coefficients, whole positive ``Nu``/``Nv``.
    Raises :class:`UserError` naming the file and the key."""
    path = Path(path)
    data = _read_json(path)
    if not isinstance(data, dict):
        raise UserError(f"{path}: expected a JSON object")
    keys = next((k for k in _CAMERA_KEYS if k[0] in data), None)
    if keys is None:
        raise UserError(f"{path}: no 'cameraMatrix' (or 'K') entry")
    k_key, d_key = keys
    size = (_image_side(data, "Nu", path), _image_side(data, "Nv", path))
    try:
        K = torch.tensor(data[k_key], dtype=torch.float64)
        dist = torch.tensor(data.get(d_key, [0.0] * 5), dtype=torch.float64).flatten()
    except (TypeError, ValueError, RuntimeError) as exc:
        raise UserError(f"{path}: bad '{k_key}' or '{d_key}': {exc}") from None
    problem = _matrix_problem(K, size)
    if problem is not None:
        raise UserError(f"{path}: '{k_key}' {problem}")
    if dist.shape != (5,) or not torch.isfinite(dist).all():
        raise UserError(f"{path}: '{d_key}' must hold 5 finite numbers (k1, k2, p1, p2, k3)")
    return Camera(K=K, dist=dist, image_size=size)


def canonical_split(name: str) -> str:
    """``"train"`` → ``"synthetic/train"`` etc.; raises :class:`UserError` for unknown names."""
    name = SPLIT_ALIASES.get(name, name)
    if name not in SPLITS:
        known = sorted({*SPLITS, *SPLIT_ALIASES})
        raise UserError(f"unknown split {name!r}; expected one of {known}")
    return name


def _parse_entry(item: object) -> tuple[str, tuple[float, ...], tuple[float, ...]]:
    if not isinstance(item, dict):
        raise ValueError("entry must be a JSON object")
    filename = item.get("filename")
    if not isinstance(filename, str) or not filename:
        raise ValueError("missing 'filename'")
    keys = next((k for k in _LABEL_KEYS if k[0] in item), None)
    if keys is None:
        raise ValueError("missing 'q_vbs2tango_true' (or 'q_vbs2tango')")
    if keys[1] not in item:
        raise ValueError(f"missing '{keys[1]}'")
    return filename, _numbers(item[keys[0]], 4, keys[0]), _numbers(item[keys[1]], 3, keys[1])


class SpeedPlusRoot:
    """A SPEED+ dataset root (real or synthetic).

    Attributes:
        root: the folder.
        camera: its :class:`Camera`, read from ``camera.json`` when opened.
    """

    def __init__(self, root: str | Path, allow_outside_root: bool | None = None) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise UserError(f"{self.root}: dataset root not found")
        self.allow_outside_root = (
            outside_root_allowed() if allow_outside_root is None else allow_outside_root
        )
        self.real_root = Path(os.path.realpath(self.root))
        self.camera = read_camera(self.root / "camera.json")
        self._mask_names: dict[str, set[str]] = {}

    @property
    def enclosing_root(self) -> Path | None:
        """The resolved root every dataset file must lie in (the ``root`` argument of
        :func:`paidvit.files.regular_file`), or None when the user allows any place."""
        return None if self.allow_outside_root else self.real_root

    def label_file(self, split: str) -> Path:
        folder, file = SPLITS[canonical_split(split)]
        return self.root / folder / file

    def available_splits(self) -> list[str]:
        """The canonical split names whose label file exists (of any file type: a FIFO or a
        dangling symlink is then reported by the readers, not silently skipped)."""
        return [name for name in SPLITS if os.path.lexists(self.label_file(name))]

    def _mask_path(self, folder: str, filename: str) -> Path | None:
        if folder not in self._mask_names:
            mask_dir = self.root / folder / "masks"
            names = {p.name for p in mask_dir.iterdir()} if mask_dir.is_dir() else set()
            self._mask_names[folder] = names
        names = self._mask_names[folder]
        for candidate in (Path(filename).stem + ".png", filename):
            if candidate in names:
                return self.root / folder / "masks" / candidate
        return None

    def read_split(self, split: str) -> tuple[list[SampleRecord], list[EntryProblem]]:
        """All parseable records of a split, and the entries that could not be parsed.

        Raises :class:`UserError` when the label file is missing, is not JSON or not a list.
        """
        name = canonical_split(split)
        folder, _ = SPLITS[name]
        path = self.label_file(name)
        data = _read_json(path)
        if not isinstance(data, list):
            raise UserError(f"{path}: expected a JSON list of label entries")
        records, problems = [], []
        for i, item in enumerate(data):
            try:
                filename, q, t = _parse_entry(item)
                if escaping_name(filename) and not self.allow_outside_root:
                    raise ValueError(f"file name {filename!r} leads outside the dataset root; "
                                     f"{OPT_IN_HINT}")  # fmt: skip
            except ValueError as exc:
                fname = item.get("filename") if isinstance(item, dict) else None
                problems.append(
                    EntryProblem(path, i, fname if isinstance(fname, str) else None, str(exc))
                )
                continue
            records.append(SampleRecord(
                domain=name, filename=filename,
                image_path=self.root / folder / "images" / filename,
                mask_path=self._mask_path(folder, filename),
                q_wxyz=q, t_cam_obj_m=t, entry=i,  # type: ignore[arg-type]
            ))  # fmt: skip
        return records, problems

    def split(self, name: str) -> list[SampleRecord]:
        """The records of a split; raises :class:`UserError` if any entry cannot be parsed.

        ``name``: ``"synthetic/train"``, ``"synthetic/validation"`` (aliases ``"train"``,
        ``"validation"``), ``"lightbox"`` or ``"sunlamp"``.
        """
        records, problems = self.read_split(name)
        if problems:
            p = problems[0]
            raise UserError(
                f"{p.file}: entry {p.entry}: {p.message} "
                f"({len(problems)} bad entries; see `paidvit data check`)"
            )
        return records


def open_speedplus(root: str | Path, allow_outside_root: bool | None = None) -> SpeedPlusRoot:
    """Open a SPEED+ root; raises :class:`UserError` if it or its ``camera.json`` is unusable.

    ``allow_outside_root``: read label file names that are absolute, climb out with
    ``..`` or resolve through symlinks outside the root (default: the user's opt-in,
    :func:`paidvit.files.outside_root_allowed`); refused otherwise.
    """
    return SpeedPlusRoot(root, allow_outside_root)
