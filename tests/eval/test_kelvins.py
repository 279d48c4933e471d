"""Kelvins submission files: exact round trip, and one message per malformed case."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from paidvit.data import open_speedplus
from paidvit.errors import UserError
from paidvit.eval.kelvins import FIELDS, read_submission, write_submission
from paidvit.eval.predictions import DomainPredictions

from .labels import write_label_root


def _lines(tmp_path: Path, predictions: list[DomainPredictions]) -> list[str]:
    path = write_submission(tmp_path / "submission.csv", predictions)
    return path.read_text().splitlines()


def _score_text(tmp_path: Path, root: Path, text: str | bytes) -> list[DomainPredictions]:
    path = tmp_path / "bad.csv"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return read_submission(path, open_speedplus(root))


def test_written_file_is_exactly_the_kelvins_format(tmp_path, label_root, label_predictions):
    validation = replace(label_predictions[0], domain="synthetic/validation")
    lines = _lines(tmp_path, [validation, *label_predictions])
    assert len(lines) == sum(len(p) for p in label_predictions)  # validation is not submitted
    for line in lines:
        fields = line.split(",")
        assert len(fields) == len(FIELDS) and fields[0] in ("lightbox", "sunlamp")
        assert re.fullmatch(r"img\d{6}\.jpg", fields[1])
        assert all(np.isfinite(float(x)) for x in fields[2:])


def test_round_trip_is_exact_and_matches_by_name(tmp_path, label_root, label_predictions):
    lines = _lines(tmp_path, label_predictions)
    shuffled = [lines[i] for i in np.random.default_rng(0).permutation(len(lines))]
    read = _score_text(tmp_path, label_root, "\r\n".join(shuffled) + "\r\n")
    assert [p.domain for p in read] == ["lightbox", "sunlamp"]
    for got, want in zip(read, label_predictions, strict=True):
        assert got.filenames == want.filenames
        for name in ("q_pred", "t_pred", "q_gt", "t_gt"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
        assert got.scores().summary() == want.scores().summary()


def test_writing_nothing_to_submit_is_an_error(tmp_path, label_predictions):
    validation = replace(label_predictions[0], domain="synthetic/validation")
    with pytest.raises(UserError, match="nothing to submit"):
        write_submission(tmp_path / "s.csv", [validation])


# (name, edit of the good lines, expected message pattern); line numbers are 1-based.
CASES = [
    (
        "too few fields",
        lambda ls: ls[:2] + ["lightbox,img000003.jpg,1,0,0,0,0.1,0.2"] + ls[3:],
        r"line 3: malformed line: expected 9 comma-separated fields .* got 8",
    ),
    (
        "too many fields",
        lambda ls: ls[:1] + [ls[1] + ",7"] + ls[2:],
        r"line 2: malformed line: expected 9 .* got 10",
    ),
    (
        "header",
        lambda ls: [",".join(FIELDS)] + ls,
        r"line 1: unexpected header line \(a Kelvins submission has no header\)",
    ),
    ("empty line", lambda ls: ls[:4] + [""] + ls[4:], r"line 5: empty line"),
    (
        "text in a number",
        lambda ls: ls[:3] + [ls[3].rsplit(",", 1)[0] + ",far"] + ls[4:],
        r"line 4: field r3 is not a number: 'far'",
    ),
    (
        "nan",
        lambda ls: [_set_field(ls[0], 3, "nan")] + ls[1:],
        r"line 1: field q2 is not finite: 'nan'",
    ),
    (
        "inf",
        lambda ls: ls[:6] + [_set_field(ls[6], 7, "-inf")] + ls[7:],
        r"line 7: field r2 is not finite: '-inf'",
    ),
    (
        "zero quaternion",
        lambda ls: ls[:1] + [_zero_q(ls[1])] + ls[2:],
        r"line 2: the quaternion q1..q4 is zero",
    ),
    (
        "unknown category",
        lambda ls: ls[:2] + [ls[2].replace("lightbox", "synthetic", 1)] + ls[3:],
        r"line 3: unknown category 'synthetic' \(expected lightbox or sunlamp\)",
    ),
    (
        "empty filename",
        lambda ls: ls[:1] + [_set_field(ls[1], 1, "")] + ls[2:],
        r"line 2: empty filename",
    ),
    (
        "duplicate",
        lambda ls: ls + [ls[1]],
        r"line 10: duplicate row for lightbox/img000002.jpg \(first at line 2\)",
    ),
    (
        "extra",
        lambda ls: ls + [_set_field(ls[0], 1, "img999999.jpg")],
        r"line 10: lightbox/img999999.jpg has no label in .*lightbox/test.json",
    ),
    (
        "missing",
        lambda ls: ls[:2] + ls[3:],
        r"missing rows: 1 lightbox image\(s\) have no line, first img000003.jpg "
        r"\(.*lightbox/test.json entry 2\)",
    ),
]


def _set_field(line: str, index: int, value: str) -> str:
    fields = line.split(",")
    fields[index] = value
    return ",".join(fields)


def _zero_q(line: str) -> str:
    for i in range(2, 6):
        line = _set_field(line, i, "0.0")
    return line


@pytest.mark.parametrize("name, edit, message", CASES, ids=[c[0] for c in CASES])
def test_every_malformed_case_names_its_line(
    tmp_path, label_root, label_predictions, name, edit, message
):
    lines = edit(_lines(tmp_path, label_predictions))
    with pytest.raises(UserError, match=message) as info:
        _score_text(tmp_path, label_root, "\n".join(lines) + "\n")
    assert str(info.value).startswith(str(tmp_path / "bad.csv"))
    assert "\n" not in str(info.value)


def test_all_problems_are_counted_with_their_lines(tmp_path, label_root, label_predictions):
    lines = _lines(tmp_path, label_predictions)
    lines[1] = _set_field(lines[1], 4, "nan")
    lines[5] = lines[5].replace("sunlamp", "moon", 1)
    lines.append(lines[0])
    with pytest.raises(UserError) as info:
        _score_text(tmp_path, label_root, "\n".join(lines))
    msg = str(info.value)
    assert "line 2: field q3 is not finite" in msg
    assert "(+4 more problem(s): line 6, line 10, missing rows, missing rows)" in msg


def test_category_without_labels(tmp_path, label_predictions):
    root = write_label_root(tmp_path / "only_lightbox", {"lightbox": 5})
    lines = _lines(tmp_path, label_predictions)
    with pytest.raises(
        UserError,
        match=r"line 6: category 'sunlamp' has no labels \(.*sunlamp/"
        r"test.json not found\)",
    ):
        _score_text(tmp_path, root, "\n".join(lines))
    lightbox_only = "\n".join(ln for ln in lines if ln.startswith("lightbox"))
    assert [p.domain for p in _score_text(tmp_path, root, lightbox_only)] == ["lightbox"]


@pytest.mark.parametrize(
    "content, message",
    [
        (b"", r"empty file \(expected one line per lightbox and sunlamp image\)"),
        (b"\n", r"line 1: empty line"),
        (b"lightbox,img\xff.jpg,1,0,0,0,0,0,5\n", r"not UTF-8 text"),
    ],
    ids=["empty file", "only a newline", "not utf-8"],
)
def test_unreadable_files(tmp_path, label_root, content, message):
    with pytest.raises(UserError, match=message):
        _score_text(tmp_path, label_root, content)


def test_missing_submission_file(tmp_path, label_root):
    with pytest.raises(UserError, match="submission file not found"):
        read_submission(tmp_path / "nope.csv", open_speedplus(label_root))
