"""Boxes files: a user's target boxes for ``submit`` and ``evaluate`` (docs/conventions.md §9).

A boxes file is a CSV with no header and one line per image::

    category,filename,x1,y1,x2,y2

``category`` is the image's domain (``lightbox``, ``sunlamp``; ``validation`` or
``synthetic/validation`` for synthetic validation), ``x1 < x2`` and ``y1 < y2`` the box in
full-image pixels (pixel centres at integers, docs/conventions.md §2), inside the image
``[-0.5, W − 0.5] × [-0.5, H − 0.5]``. :func:`read_boxes_file` validates it as strictly as
a submission, every problem with its line number: malformed lines (field count, a
header, empty lines, text or non-finite numbers: numbers follow the strict ASCII grammar
of :mod:`paidvit.eval.csv_text`), unknown categories, empty file names,
boxes outside the image or inverted, duplicate rows, rows for images that are not there
(extra) and images without a row (missing). Rows of a known domain that is not being
predicted are ignored, so one file can serve several commands.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import torch
from torch import Tensor

from ..data.speedplus import SPLITS, canonical_split
from ..errors import UserError
from .csv_text import parse_number
from .kelvins import _raise_problems, parse_lines

BOX_FIELDS: tuple[str, ...] = ("category", "filename", "x1", "y1", "x2", "y2")
"""The six fields of a boxes-file line, in order."""


@dataclass(frozen=True)
class BoxRow:
    """One parsed line: canonical domain, file name, box ``(x1, y1, x2, y2)``, line number."""

    domain: str
    filename: str
    box: tuple[float, float, float, float]
    line: int


def _category(text: str) -> str | None:
    try:
        return canonical_split(text)
    except UserError:
        return None


def _parse_box_line(
    text: str, line: int, image_size: tuple[int, int]
) -> tuple[BoxRow | None, str | None]:
    """Parse one line: ``(row, None)`` or ``(None, problem)``."""
    from ..inference.predictor import validate_box

    if not text.strip():
        return None, f"line {line}: empty line"
    fields = [f.strip() for f in text.split(",")]
    if line == 1 and fields[0].lower() == "category":
        return None, "line 1: unexpected header line (a boxes file has no header)"
    if len(fields) != len(BOX_FIELDS):
        return None, (f"line {line}: malformed line: expected {len(BOX_FIELDS)} comma-separated "
                      f"fields ({','.join(BOX_FIELDS)}), got {len(fields)}")  # fmt: skip
    domain = _category(fields[0])
    if domain is None or domain == "synthetic/train":
        known = ", ".join(s for s in SPLITS if s != "synthetic/train")
        return None, f"line {line}: unknown category {fields[0]!r} (expected {known})"
    if not fields[1]:
        return None, f"line {line}: empty filename"
    values = []
    for name, value_text in zip(BOX_FIELDS[2:], fields[2:], strict=True):
        try:
            values.append(parse_number(value_text))  # the strict ASCII grammar
        except ValueError as exc:
            return None, f"line {line}: field {name} is {exc}: {value_text!r}"
    try:
        validate_box(values, image_size, f"line {line}")
    except UserError as exc:
        return None, str(exc)
    return BoxRow(domain, fields[1], tuple(values), line), None  # type: ignore[arg-type]


def parse_boxes_file(path: Path, image_size: tuple[int, int]) -> tuple[list[BoxRow], list[str]]:
    """Every well-formed row of a boxes file, and one message per malformed line."""
    empty = "empty file (expected one line per image: category,filename,x1,y1,x2,y2)"
    return parse_lines(path, "boxes", empty, partial(_parse_box_line, image_size=image_size))


def _match(
    rows: list[BoxRow], images: Mapping[str, Sequence[str]], folders: Mapping[str, str]
) -> tuple[dict[tuple[str, str], Tensor], list[str]]:
    """Rows paired with the images; duplicate, extra and missing rows as problems."""
    problems: list[str] = []
    first_line: dict[tuple[str, str], int] = {}
    names = {domain: set(files) for domain, files in images.items()}
    boxes: dict[tuple[str, str], Tensor] = {}
    for row in rows:
        key = (row.domain, row.filename)
        if key in first_line:
            problems.append(f"line {row.line}: duplicate row for {row.domain}/{row.filename} "
                            f"(first at line {first_line[key]})")  # fmt: skip
            continue
        first_line[key] = row.line
        if row.domain not in images:
            continue  # a known domain this command does not predict
        if row.filename not in names[row.domain]:
            problems.append(f"line {row.line}: {row.domain}/{row.filename} is not an image of "
                            f"{folders[row.domain]}")  # fmt: skip
            continue
        boxes[key] = torch.tensor(row.box, dtype=torch.float64)
    for domain, files in images.items():
        missing = [f for f in files if (domain, f) not in boxes]
        if missing:
            problems.append(f"missing rows: {len(missing)} {domain} image(s) have no line, "
                            f"first {missing[0]} ({folders[domain]})")  # fmt: skip
    return boxes, problems


def read_boxes_file(
    path: str | Path,
    images: Mapping[str, Sequence[str]],
    image_size: tuple[int, int],
    folders: Mapping[str, str] | None = None,
) -> dict[tuple[str, str], Tensor]:
    """Read and strictly validate a boxes file against the images to predict.

    Args:
        path: the CSV.
        images: canonical domain → the file names of its images that need a box.
        image_size: ``(W, H)`` of the images (the camera's).
        folders: domain → where its images are, for messages (default: the domain name).
    Returns:
        ``(domain, filename)`` → box ``(4,)`` float64 for every image of ``images``.
    Raises:
        UserError: naming the first problem with its line number, the count and the lines
            of the others.
    """
    path = Path(path)
    rows, problems = parse_boxes_file(path, image_size)
    boxes, match_problems = _match(rows, images, folders or {d: d for d in images})
    problems += match_problems
    if problems:
        _raise_problems(path, problems)
    return boxes
