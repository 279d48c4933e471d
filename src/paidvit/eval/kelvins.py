"""Kelvins SPEED+ submission files: writing, strict reading and scoring (docs/conventions.md §9).

A submission is a CSV with no header and one line per hardware-in-the-loop image::

    category,filename,q1,q2,q3,q4,r1,r2,r3

``category`` is ``lightbox`` or ``sunlamp``, ``q1..q4`` the quaternion scalar-first
(wxyz, as ``q_vbs2tango_true`` in the labels) and ``r1..r3`` the translation
``t_cam_obj`` in metres (as ``r_Vo2To_vbs_true``). Nothing else is allowed.

:func:`read_submission` validates a file strictly against the labels of a SPEED+ root
and reports every problem with its line number: malformed lines (wrong field count, a
header, empty lines, text where a number belongs: numbers follow the strict ASCII
grammar of :mod:`paidvit.eval.csv_text`, so ``1_0`` or ``١`` is refused), unknown
categories, non-finite numbers, a zero quaternion, duplicate rows, rows without a label
(extra) and labelled images without a row (missing, named by label-file entry).

:func:`write_submission` writes only lines that read back exactly: a file name the
format cannot hold (a comma, a line break) is refused, not quoted, and a file name is
never altered (a leading ``=`` is written as is: this file goes to the Kelvins server,
not to a spreadsheet; ``predictions.csv`` is the human-facing file).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..constants import HIL_DOMAINS
from ..data import SampleRecord, SpeedPlusRoot
from ..errors import UserError
from ..files import regular_file, write_text
from .csv_text import format_number, parse_number
from .predictions import DomainPredictions

FIELDS: tuple[str, ...] = ("category", "filename", "q1", "q2", "q3", "q4", "r1", "r2", "r3")
"""The nine fields of a submission line, in order."""
MAX_LISTED_PROBLEMS = 10
"""How many further problem locations the error message names after the first."""


@dataclass(frozen=True)
class SubmissionRow:
    """One parsed line: category, file name, quaternion wxyz, ``t_cam_obj`` (m), line number."""

    category: str
    filename: str
    q_wxyz: tuple[float, float, float, float]
    t_m: tuple[float, float, float]
    line: int


def format_line(category: str, filename: str, q_wxyz: Iterable[float], t_m: Iterable[float]) -> str:
    """One submission line (shortest round-trip floats, so scoring sees the exact values).

    Raises ValueError when the line would not read back as exactly these values: a
    non-finite number, a zero quaternion, or a file name the format cannot hold (a
    comma, a line break, surrounding spaces: the Kelvins format has no quoting).
    """
    if filename and ("," in filename or [filename] != filename.strip().splitlines()):
        raise ValueError(
            f"the file name {filename!r} cannot be written in a Kelvins submission (no "
            "quoting: commas, line breaks and surrounding spaces cannot be represented)"
        )
    line = f"{category},{filename},{','.join(format_number(float(x)) for x in (*q_wxyz, *t_m))}"
    row, problem = _parse_line(line, 0)
    if problem is not None:
        raise ValueError(problem.removeprefix("line 0: "))
    return line


def write_submission(path: str | Path, predictions: Iterable[DomainPredictions]) -> Path:
    """Write the lightbox and sunlamp predictions as a Kelvins submission; returns the path.

    Other domains (synthetic validation) are not part of a submission and are skipped.
    Raises :class:`UserError` when no lightbox or sunlamp predictions are given, or when
    a row could not be read back exactly (:func:`format_line`); nothing is written then.
    """
    path = Path(path)
    lines = []
    for p in predictions:
        if p.domain not in HIL_DOMAINS:
            continue
        for name, q, t in zip(p.filenames, p.q_pred, p.t_pred, strict=True):
            try:
                lines.append(format_line(p.domain, name, q, t))
            except ValueError as exc:
                raise UserError(f"{path}: cannot write {p.domain} image {name!r}: {exc}") from None
    if not lines:
        raise UserError(f"{path}: nothing to submit (no lightbox or sunlamp predictions)")
    return write_text(path, "\n".join(lines) + "\n")


def _parse_line(text: str, line: int) -> tuple[SubmissionRow | None, str | None]:
    """Parse one line: ``(row, None)`` or ``(None, problem)``."""
    if not text.strip():
        return None, f"line {line}: empty line"
    fields = [f.strip() for f in text.split(",")]
    if line == 1 and fields[0].lower() == "category":
        return None, "line 1: unexpected header line (a Kelvins submission has no header)"
    if len(fields) != len(FIELDS):
        return None, (
            f"line {line}: malformed line: expected {len(FIELDS)} comma-separated "
            f"fields ({','.join(FIELDS)}), got {len(fields)}"
        )
    category, filename = fields[0], fields[1]
    if category not in HIL_DOMAINS:
        return None, f"line {line}: unknown category {category!r} (expected lightbox or sunlamp)"
    if not filename:
        return None, f"line {line}: empty filename"
    values = []
    for name, text_value in zip(FIELDS[2:], fields[2:], strict=True):
        try:
            values.append(parse_number(text_value))
        except ValueError as exc:
            return None, f"line {line}: field {name} is {exc}: {text_value!r}"
    if not any(values[:4]):  # any other finite quaternion normalises (paidvit.metrics)
        return None, f"line {line}: the quaternion q1..q4 is zero"
    q, t = tuple(values[:4]), tuple(values[4:])
    return SubmissionRow(category, filename, q, t, line), None  # type: ignore[arg-type]


def parse_lines(
    path: Path, kind: str, empty: str, parse_line: Callable[[str, int], tuple[Any, str | None]]
) -> tuple[list[Any], list[str]]:
    """The strict line reader of headerless CSVs (submissions, boxes files).

    UTF-8 (a byte-order mark allowed), any line ends; ``parse_line(text, line_number)``
    gives ``(row, None)`` or ``(None, problem)``. Returns every well-formed row and one
    message per malformed line (``empty`` for an empty file). Raises :class:`UserError`
    for a missing or undecodable file (``kind`` names it).
    """
    regular_file(path, f"{kind} file", missing=f"{kind} file not found")
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    lines = text.splitlines()
    if not lines:
        return [], [empty]
    rows, problems = [], []
    for number, line_text in enumerate(lines, start=1):
        row, problem = parse_line(line_text, number)
        if row is not None:
            rows.append(row)
        else:
            problems.append(problem)
    return rows, problems


def parse_submission(path: str | Path) -> tuple[list[SubmissionRow], list[str]]:
    """All well-formed rows of a submission file and one message per malformed line."""
    empty = "empty file (expected one line per lightbox and sunlamp image)"
    return parse_lines(Path(path), "submission", empty, _parse_line)


def match_labels(
    rows: list[SubmissionRow],
    labels: Mapping[str, list[SampleRecord]],
    label_files: Mapping[str, Path],
) -> tuple[list[DomainPredictions], list[str]]:
    """Pair rows with labels by ``(category, filename)``; report duplicate, extra, missing rows.

    ``labels`` maps each category that has labels to its records; ``label_files`` maps
    every HIL category to its label file (for messages).
    """
    problems: list[str] = []
    first_line: dict[tuple[str, str], int] = {}
    by_key: dict[tuple[str, str], SubmissionRow] = {}
    names = {category: {r.filename for r in records} for category, records in labels.items()}
    for row in rows:
        key = (row.category, row.filename)
        if key in first_line:
            problems.append(
                f"line {row.line}: duplicate row for {row.category}/{row.filename} "
                f"(first at line {first_line[key]})"
            )
            continue
        first_line[key] = row.line
        if row.category not in labels:
            problems.append(
                f"line {row.line}: category {row.category!r} has no labels "
                f"({label_files[row.category]} not found)"
            )
        elif row.filename not in names[row.category]:
            problems.append(
                f"line {row.line}: {row.category}/{row.filename} has no label in "
                f"{label_files[row.category]}"
            )
        else:
            by_key[key] = row
    predictions = []
    for category, records in labels.items():
        missing = [r for r in records if (category, r.filename) not in by_key]
        if missing:
            r = missing[0]
            problems.append(
                f"missing rows: {len(missing)} {category} image(s) have no line, "
                f"first {r.filename} ({label_files[category]} entry {r.entry})"
            )
            continue
        predictions.append(_domain_predictions(category, records, by_key))
    return predictions, problems


def _domain_predictions(
    category: str, records: list[SampleRecord], by_key: Mapping[tuple[str, str], SubmissionRow]
) -> DomainPredictions:
    rows = [by_key[(category, r.filename)] for r in records]
    return DomainPredictions(
        domain=category,
        filenames=[r.filename for r in records],
        entries=np.array([r.entry for r in records], dtype=np.int64),
        q_pred=np.array([row.q_wxyz for row in rows], dtype=np.float64),
        t_pred=np.array([row.t_m for row in rows], dtype=np.float64),
        q_gt=np.array([r.q_wxyz for r in records], dtype=np.float64),
        t_gt=np.array([r.t_cam_obj_m for r in records], dtype=np.float64),
        box_source="submission",
    )


def hil_labels(root: SpeedPlusRoot) -> tuple[dict[str, list[SampleRecord]], dict[str, Path]]:
    """The records of every HIL domain whose label file exists, and every HIL label file path."""
    files = {d: root.label_file(d) for d in HIL_DOMAINS}
    from ..data.checks import checked_labels  # NaN or impossible label poses: one line

    labels = {d: checked_labels(root, d) for d in HIL_DOMAINS if files[d].is_file()}
    if not labels:
        raise UserError(f"{root.root}: no lightbox/test.json or sunlamp/test.json to score against")
    return labels, files


def _raise_problems(path: Path, problems: list[str]) -> None:
    more = problems[1 : 1 + MAX_LISTED_PROBLEMS]
    where = [p.split(":", 1)[0] for p in more]
    suffix = ""
    if len(problems) > 1:
        listed = ", ".join(where) + (", ..." if len(problems) > 1 + MAX_LISTED_PROBLEMS else "")
        suffix = f" (+{len(problems) - 1} more problem(s): {listed})"
    raise UserError(f"{path}: {problems[0]}{suffix}")


def read_submission(path: str | Path, root: SpeedPlusRoot) -> list[DomainPredictions]:
    """Read and strictly validate a submission against ``root``'s HIL labels.

    Returns one :class:`DomainPredictions` per HIL domain with labels, in label order.
    Raises :class:`UserError` naming the first problem with its line number, the count
    and the lines of the others.
    """
    path = Path(path)
    rows, problems = parse_submission(path)
    labels, files = hil_labels(root)
    predictions, match_problems = match_labels(rows, labels, files)
    problems += match_problems
    if problems:
        _raise_problems(path, problems)
    return predictions
