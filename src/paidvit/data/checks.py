"""Validation of a SPEED+ root: every problem named with its file and entry.

``paidvit data check ROOT`` prints a :class:`CheckReport`; training calls
:func:`prepare_records`, which refuses a broken split unless ``skip_bad`` is set, in
which case the skipped samples are written to the run folder (``skipped_samples.json``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .speedplus import SampleRecord, SpeedPlusRoot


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
        return f"{where}{name}: {self.message}"


@dataclass
class CheckReport:
    """The result of :func:`check_dataset`.

    Attributes:
        problems: every problem found, in split and entry order.
        entries: split name → number of label entries read.
    """

    problems: list[Problem] = field(default_factory=list)
    entries: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.problems

    def bad_keys(self) -> set[tuple[str, int]]:
        """``(split, entry)`` of every bad sample (see :attr:`SampleRecord.key`)."""
        raise NotImplementedError

    def summary(self, max_problems: int = 20) -> str:
        """A printable summary: one line per split, then up to ``max_problems`` problems."""
        raise NotImplementedError


def check_dataset(
    root: str | Path | SpeedPlusRoot, splits: list[str] | None = None, *, decode: bool = True
) -> CheckReport:
    """Check a SPEED+ root: camera, label files, images, masks and poses.

    Args:
        root: the folder or an opened root.
        splits: split names (aliases allowed); None = every split whose label file exists.
        decode: fully decode images (catches truncated files); False reads headers only.
    """
    raise NotImplementedError


def filter_records(records: list[SampleRecord], report: CheckReport) -> list[SampleRecord]:
    """The records that have no problem in ``report``."""
    raise NotImplementedError


def write_skipped(report: CheckReport, run_dir: str | Path) -> Path:
    """Write the problems to ``run_dir/skipped_samples.json``; returns the path."""
    raise NotImplementedError


def prepare_records(
    root: SpeedPlusRoot,
    split: str,
    *,
    skip_bad: bool,
    run_dir: str | Path | None = None,
    decode: bool = False,
) -> list[SampleRecord]:
    """The trainer's entry point: checked records of one split.

    Raises :class:`~paidvit.errors.UserError` naming the first problem when the split
    has any and ``skip_bad`` is False; otherwise drops the bad samples, writes them to
    ``run_dir`` (when given) and logs how many were skipped.
    """
    raise NotImplementedError
