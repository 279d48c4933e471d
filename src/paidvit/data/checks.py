"""Validation of a SPEED+ root: every problem named with its file and entry.

``paidvit data check ROOT`` prints a :class:`CheckReport`; training calls
:func:`prepare_records`, which refuses a broken split unless ``skip_bad`` is set, in
which case the skipped samples are written to the run folder (``skipped_samples.json``).
"""

from __future__ import annotations

import logging
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..constants import MIN_BOX_SIDE_PX, UNIT_QUATERNION_TOLERANCE
from ..errors import UserError
from ..files import write_json
from ..geometry import box_from_points, speedplus_label_to_pose
from .images import image_size_from_header, mask_outline, read_mask
from .speedplus import Camera, SampleRecord, SpeedPlusRoot, canonical_split, open_speedplus
from .views import BODY_POINTS_M, keypoint_outline

logger = logging.getLogger(__name__)

SKIPPED_FILE = "skipped_samples.json"


@dataclass(frozen=True)
class Problem:
    """One problem: the file it is in, the label entry (or None) and a one-line message."""

    split: str
    file: str
    entry: int | None
    filename: str | None
    message: str

    def __str__(self) -> str:
        where = self.file if self.entry is None else f"{self.file}: entry {self.entry}"
        name = f" ({self.filename})" if self.filename else ""
        return f"{where}{name}: {self.message}" if where else self.message


@dataclass
class CheckReport:
    """The result of :func:`check_dataset`.

    Attributes:
        root: the dataset folder.
        problems: every problem found, in split and entry order.
        entries: split name → number of label entries read.
        masks: split name → number of its images with a mask file (docs/conventions.md §3).
    """

    root: str
    problems: list[Problem] = field(default_factory=list)
    entries: dict[str, int] = field(default_factory=dict)
    masks: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.problems

    def bad_keys(self) -> set[tuple[str, int]]:
        """``(split, entry)`` of every bad sample (see :attr:`SampleRecord.key`)."""
        return {(p.split, p.entry) for p in self.problems if p.entry is not None}

    def summary(self, max_problems: int = 20) -> str:
        """A printable summary: one line per split, then up to ``max_problems`` problems."""
        lines = [f"{self.root}:"]
        for split, n in self.entries.items():
            bad = len({p.entry for p in self.problems if p.split == split})
            masks = mask_coverage_words(self.masks.get(split, 0), n)
            lines.append(f"  {split:<22} {n:>7} entries  {bad:>5} bad  masks: {masks}")
        for p in self.problems[:max_problems]:
            lines.append(f"  {p}")
        if len(self.problems) > max_problems:
            lines.append(f"  ... and {len(self.problems) - max_problems} more problems")
        total = sum(self.entries.values())
        verdict = "clean" if self.ok else f"{len(self.problems)} problems"
        lines.append(f"{verdict}: {len(self.entries)} splits, {total} entries")
        return "\n".join(lines)


def mask_coverage_words(with_mask: int, total: int) -> str:
    """``all 240``, ``none`` or ``120 of 240 (partial)``: a split's mask coverage."""
    if total and with_mask == total:
        return f"all {total}"
    if with_mask == 0:
        return "none"
    return f"{with_mask} of {total} (partial)"


def _pose_problems(record: SampleRecord, camera: Camera) -> list[str]:
    """Label values: finite unit quaternion, translation and keypoints in front, box in view."""
    q, t = record.q_wxyz, record.t_cam_obj_m
    if not all(math.isfinite(v) for v in (*q, *t)):
        return ["non-finite quaternion or translation"]
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
        return [f"non-unit quaternion (norm {norm:.6g})"]
    if t[2] <= 0:
        return [f"translation behind the camera (z = {t[2]:.6g} m)"]
    R, t_ = speedplus_label_to_pose(torch.tensor(q, dtype=torch.float64),
                                    torch.tensor(t, dtype=torch.float64))  # fmt: skip
    if ((BODY_POINTS_M @ R.T + t_)[:, 2] <= 0).any():
        return ["keypoints behind the camera"]
    box = box_from_points(keypoint_outline(R, t_, camera).points, camera.image_size)
    if min(box[2] - box[0], box[3] - box[1]) < MIN_BOX_SIDE_PX:
        return ["box outside the image (projected keypoints)"]
    return []


def _size_problem(what: str, size: tuple[int, int], expected: tuple[int, int], other: str) -> str:
    return f"{what} is {size[0]}x{size[1]}, {other} is {expected[0]}x{expected[1]}"


def _file_problems(
    record: SampleRecord, camera: Camera, decode: bool, root: Path | None
) -> list[str]:
    """Image and mask files: present, regular, inside ``root`` (when given), readable, of
    the camera's size; a non-empty mask."""
    try:
        size = image_size_from_header(record.image_path, decode, root)
    except UserError as exc:
        return [f"image: {exc}"]
    problems = []
    if size != camera.image_size:
        problems.append(_size_problem("image", size, camera.image_size, "camera.json"))
    if record.mask_path is None:
        return problems
    try:
        mask_size = image_size_from_header(record.mask_path, decode, root)
    except UserError as exc:
        return [*problems, f"mask: {exc}"]
    if mask_size != size:
        problems.append(_size_problem("mask size", mask_size, size, "image"))
    elif decode:
        hull = mask_outline(read_mask(record.mask_path), hull=False)
        if hull is None:
            problems.append("box outside the image (empty mask)")
        elif np.ptp(hull, axis=0).min() + 1 < MIN_BOX_SIDE_PX:
            problems.append("box outside the image (mask box smaller than 2 px)")
    return problems


def _label_problems(records: list[SampleRecord], camera: Camera) -> dict[int, list[str]]:
    """Per entry: duplicate file names and impossible label poses (no file is read)."""
    seen: dict[str, int] = {}
    per_record: dict[int, list[str]] = {}
    for r in records:
        if r.filename in seen:
            per_record.setdefault(r.entry, []).append(
                f"duplicate file name (also entry {seen[r.filename]})"
            )
        seen.setdefault(r.filename, r.entry)
        per_record.setdefault(r.entry, []).extend(_pose_problems(r, camera))
    return per_record


def checked_labels(root: SpeedPlusRoot, split: str) -> list[SampleRecord]:
    """The records of a split whose label values are checked, reading no image: for the
    commands that need only the labels (``score``). Raises :class:`UserError` naming
    the first bad entry, as :func:`prepare_records` does."""
    records = root.split(split)
    problems = [(e, m) for e, msgs in _label_problems(records, root.camera).items() for m in msgs]
    if problems:
        entry, message = min(problems)
        name = next(r.filename for r in records if r.entry == entry)
        raise UserError(f"{root.label_file(split)}: entry {entry} ({name}): {message} "
                        f"({len(problems)} problems; see `paidvit data check`)")  # fmt: skip
    return records


def _check_split(
    root: SpeedPlusRoot, split: str, decode: bool, workers: int
) -> tuple[list[Problem], int, int]:
    """The problems of one split, its number of label entries and of images with a mask."""
    records, bad_entries = root.read_split(split)
    problems = [Problem(split, str(p.file), p.entry, p.filename, p.message) for p in bad_entries]
    label_file = str(root.label_file(split))
    per_record = _label_problems(records, root.camera)
    with ThreadPoolExecutor(max(1, workers)) as pool:
        files = pool.map(
            lambda r: _file_problems(r, root.camera, decode, root.enclosing_root), records
        )
        for r, msgs in zip(records, files, strict=True):
            per_record.setdefault(r.entry, []).extend(msgs)
    by_entry = {r.entry: r for r in records}
    for entry, msgs in per_record.items():
        fname = by_entry[entry].filename
        problems.extend(Problem(split, label_file, entry, fname, m) for m in msgs)
    problems.sort(key=lambda p: -1 if p.entry is None else p.entry)
    masks = sum(r.mask_path is not None for r in records)
    return problems, len(records) + len(bad_entries), masks


def check_dataset(
    root: str | Path | SpeedPlusRoot,
    splits: list[str] | None = None,
    *,
    decode: bool = True,
    workers: int = 4,
) -> CheckReport:
    """Check a SPEED+ root: camera, label files, images, masks and poses.

    Args:
        root: the folder or an opened root.
        splits: split names (aliases allowed); None = every split whose label file exists.
        decode: fully and strictly decode images and masks (catches truncated and
            corrupt files and empty masks, :mod:`paidvit.data.decoding`); False reads the
            headers only (fast, what training does when it starts without --skip-bad).
        workers: threads reading files.
    Returns:
        The report; a root without a usable ``camera.json`` gives one problem for it.
    Raises:
        UserError: the root folder does not exist.
    """
    report = CheckReport(str(root.root if isinstance(root, SpeedPlusRoot) else root))
    if not Path(report.root).is_dir():
        raise UserError(f"{report.root}: dataset root not found")
    try:
        opened = root if isinstance(root, SpeedPlusRoot) else open_speedplus(root)
    except UserError as exc:
        report.problems.append(Problem("", str(Path(report.root) / "camera.json"), None, None,
                                       str(exc)))  # fmt: skip
        return report
    names = [canonical_split(s) for s in splits] if splits else opened.available_splits()
    if not names:
        report.problems.append(Problem("", report.root, None, None, "no label files found"))
    for split in names:
        try:
            problems, report.entries[split], report.masks[split] = _check_split(
                opened, split, decode, workers
            )
        except UserError as exc:
            problems, report.entries[split] = [Problem(split, "", None, None, str(exc))], 0
        report.problems.extend(problems)
    return report


def filter_records(records: list[SampleRecord], report: CheckReport) -> list[SampleRecord]:
    """The records that have no problem in ``report``."""
    bad = report.bad_keys()
    return [r for r in records if r.key not in bad]


def write_skipped(report: CheckReport, run_dir: str | Path) -> Path:
    """Write the problems to ``run_dir/skipped_samples.json``; returns the path."""
    payload = {"root": report.root, "entries": report.entries,
               "skipped": [asdict(p) for p in report.problems]}  # fmt: skip
    return write_json(Path(run_dir) / SKIPPED_FILE, payload)


def prepare_records(
    root: SpeedPlusRoot,
    split: str,
    *,
    skip_bad: bool,
    run_dir: str | Path | None = None,
    decode: bool | None = None,
    skip_hint: str = "or pass --skip-bad to train without them",
) -> list[SampleRecord]:
    """The trainer's (and the evaluation's) entry point: checked records of one split.

    Raises :class:`~paidvit.errors.UserError` naming the first problem when the split
    has any and ``skip_bad`` is False; otherwise drops the bad samples, writes them to
    ``run_dir`` (when given) and logs how many were skipped. ``decode`` (default: as
    ``skip_bad``) decodes every file strictly, so that damaged images are skipped too;
    without it only headers are read, and a damaged image is refused when it is loaded.
    ``skip_hint`` ends the refusal (empty where the command has no ``--skip-bad``).
    """
    decode = skip_bad if decode is None else decode
    report = check_dataset(root, [split], decode=decode)
    if report.ok:
        return root.split(split)
    if not skip_bad:
        raise UserError(f"{report.problems[0]} ({len(report.problems)} problems in "
                        f"{canonical_split(split)}; run `paidvit data check {root.root}`"
                        f"{', ' + skip_hint if skip_hint else ''})")  # fmt: skip
    name = canonical_split(split)
    records, _ = root.read_split(name)
    kept = filter_records(records, report)
    where = write_skipped(report, run_dir) if run_dir is not None else None
    logger.warning("%s: skipping %d of %d samples with problems%s", name,
                   report.entries[name] - len(kept), report.entries[name],
                   f" (listed in {where})" if where else "")  # fmt: skip
    if not kept:
        raise UserError(f"{canonical_split(split)}: no usable samples left after --skip-bad")
    return kept
