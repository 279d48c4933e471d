"""Every CSV paidvit writes reads back exactly through its own reader; numbers are strict.

Writers and their readers (the registry below; a module that starts writing CSV must
join it, see :func:`test_every_csv_writer_is_registered`):

* ``write_submission`` → ``parse_submission`` (Kelvins format, never altered);
* ``write_predictions_csv`` → ``read_predictions_csv`` (human-facing: quoted, formulas
  neutralised).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from paidvit.data import open_speedplus
from paidvit.errors import UserError
from paidvit.eval.csv_text import format_number, neutralise, parse_number, restore
from paidvit.eval.kelvins import parse_submission, read_submission, write_submission
from paidvit.eval.predictions import read_predictions_csv, write_predictions_csv
from paidvit.metrics import rotation_error_rad, speed_score, stable_norm
from tests.eval.labels import perturbed, random_labels, write_label_root

SRC = Path(__file__).resolve().parents[2] / "src" / "paidvit"

HOSTILE_NAMES = [
    "=HYPERLINK(\"http://x\")", "+1.jpg", "-2.jpg", "@SUM(A1).jpg", "\tTab.jpg", "\rcr.jpg",
    "'quoted.jpg", "'=both.jpg", "a,b.jpg", 'say "hi".jpg', "line\nbreak.jpg", "crlf\r\n.jpg",
    " lead.jpg", "trail.jpg ", "sep\u2028.jpg", "é.jpg", "日本.jpg", "$x^2$.jpg", "",
]  # fmt: skip
KELVINS_SAFE = {"=HYPERLINK(\"http://x\")", "+1.jpg", "-2.jpg", "@SUM(A1).jpg", "'quoted.jpg",
                "'=both.jpg", 'say "hi".jpg', "é.jpg", "日本.jpg", "$x^2$.jpg"}  # fmt: skip
"""The hostile names a Kelvins line can hold exactly (the others must be refused)."""


def _predictions(names: list[str], domain: str = "lightbox"):
    q, t = random_labels(len(names), 3)
    return replace(perturbed(domain, q, t, seed=4), filenames=names)


# --- numbers ---------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["1", "-0.5", "+.5", "5.", "1e-3", "1E+300", "-0", "007"])
def test_the_strict_grammar_accepts_plain_decimals(text):
    assert parse_number(text) == float(text)


@pytest.mark.parametrize(
    "text, why",
    [
        ("1_0", "not a number"), ("١", "not a number"), ("٣.٥", "not a number"),
        ("１", "not a number"), ("0x10", "not a number"), ("1e", "not a number"),
        ("e5", "not a number"), ("", "not a number"), ("1.5.2", "not a number"),
        (" 1", "not a number"), ("1 ", "not a number"), ("--1", "not a number"),
        ("nan", "not finite"), ("NaN", "not finite"), ("-inf", "not finite"),
        ("Infinity", "not finite"), ("1e999", "not finite"), ("-1e309", "not finite"),
    ],
)  # fmt: skip
def test_the_strict_grammar_refuses_what_float_accepts(text, why):
    with pytest.raises(ValueError, match=why):
        parse_number(text)


def test_format_number_refuses_non_finite_and_round_trips():
    for x in (0.1, -0.0, 5e-324, 1.7976931348623157e308, 1 / 3):
        assert parse_number(format_number(x)) == x
    for x in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="not finite"):
            format_number(x)


@pytest.mark.parametrize("field", ["1_0", "١", "0x1", "nan"])
def test_a_kelvins_line_with_a_non_kelvins_number_is_refused(tmp_path, field):
    root = write_label_root(tmp_path / "root", {"lightbox": 1})
    path = tmp_path / "s.csv"
    path.write_text(f"lightbox,img000001.jpg,{field},0,0,0,0,0,5\n")
    with pytest.raises(UserError, match=r"line 1: field q1 is not (a number|finite)"):
        read_submission(path, open_speedplus(root))


# --- quaternions and norms -------------------------------------------------------------


@pytest.mark.parametrize(
    "q, same_as",
    [
        ((1e-300, 0, 0, 0), (1, 0, 0, 0)), ((5e-324, 0, 0, 0), (1, 0, 0, 0)),
        ((1e300, 1e300, 0, 0), (1, 1, 0, 0)), ((1.7e308, -1.7e308, 1.7e308, 0), (1, -1, 1, 0)),
        ((1e-200, 1e-200, 1e-200, 1e-200), (1, 1, 1, 1)),
    ],
)  # fmt: skip
def test_extreme_quaternions_normalise_stably(q, same_as):
    q_gt = np.array([[0.5, 0.5, -0.5, 0.5]])
    got = rotation_error_rad(np.array([q], dtype=np.float64), q_gt)
    want = rotation_error_rad(np.array([same_as], dtype=np.float64), q_gt)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.parametrize(
    "q", [(0, 0, 0, 0), (-0.0, 0, 0, 0), (math.nan, 1, 0, 0), (math.inf, 0, 0, 0)]
)
def test_a_quaternion_that_cannot_be_normalised_is_refused(q):
    with pytest.raises(ValueError, match="q_pred row 0 cannot be normalised"):
        rotation_error_rad(np.array([q], dtype=np.float64), np.array([[1.0, 0, 0, 0]]))


def test_translation_norms_do_not_overflow():
    np.testing.assert_allclose(stable_norm(np.array([[1e300, 1e300, 0.0]])), [math.sqrt(2) * 1e300])
    np.testing.assert_allclose(stable_norm(np.array([[3e-320, 4e-320, 0.0]])), [5e-320], rtol=1e-3)
    s = speed_score([[1, 0, 0, 0]], [[1e300, 1e300, 5.0]], [[1, 0, 0, 0]], [[0, 0, 5.0]], True)
    assert np.isfinite(s.e_t).all() and s.e_t[0] > 1e299


def test_a_tiny_quaternion_in_a_submission_scores_like_its_unit_version(tmp_path):
    root = write_label_root(tmp_path / "root", {"lightbox": 1})
    record = open_speedplus(root).split("lightbox")[0]
    w, x, y, z = record.q_wxyz
    tx, ty, tz = record.t_cam_obj_m
    path = tmp_path / "s.csv"
    path.write_text(f"lightbox,img000001.jpg,{w * 1e-300},{x * 1e-300},{y * 1e-300},"
                    f"{z * 1e-300},{tx},{ty},{tz}\n")  # fmt: skip
    (pred,) = read_submission(path, open_speedplus(root))
    summary = pred.scores().summary()
    assert summary["score_mean"] == 0.0 and math.isfinite(summary["E_R_deg_mean"])


# --- every writer round-trips ----------------------------------------------------------


def test_kelvins_round_trip_of_every_name_it_can_hold(tmp_path):
    names = sorted(KELVINS_SAFE)
    pred = _predictions(names)
    path = write_submission(tmp_path / "s.csv", [pred])
    rows, problems = parse_submission(path)
    assert problems == []
    assert [r.filename for r in rows] == names  # never altered, '=' included
    np.testing.assert_array_equal([r.q_wxyz for r in rows], pred.q_pred)
    np.testing.assert_array_equal([r.t_m for r in rows], pred.t_pred)


@pytest.mark.parametrize("name", sorted(set(HOSTILE_NAMES) - KELVINS_SAFE), ids=repr)
def test_kelvins_refuses_a_name_it_cannot_hold_and_writes_nothing(tmp_path, name):
    out = tmp_path / "s.csv"
    out.write_text("previous submission\n")
    pred = _predictions(["ok.jpg", name])
    with pytest.raises(UserError, match=r"cannot write lightbox image|empty filename") as info:
        write_submission(out, [pred])
    assert "\n" not in str(info.value) and repr(name) in str(info.value)
    assert out.read_text() == "previous submission\n"


@pytest.mark.parametrize(
    "array, row, value",
    [("q_pred", 1, math.nan), ("t_pred", 0, math.inf), ("t_pred", 2, -math.inf)],
)
def test_kelvins_refuses_non_finite_and_zero_rows(tmp_path, array, row, value):
    pred = _predictions(["a.jpg", "b.jpg", "c.jpg"])
    getattr(pred, array)[row, 0] = value
    with pytest.raises(UserError, match=rf"image '{pred.filenames[row]}': .*not finite"):
        write_submission(tmp_path / "s.csv", [pred])
    pred = _predictions(["a.jpg", "b.jpg"])
    pred.q_pred[1] = 0.0
    with pytest.raises(UserError, match=r"image 'b.jpg': .*quaternion q1..q4 is zero"):
        write_submission(tmp_path / "s.csv", [pred])
    assert not (tmp_path / "s.csv").exists()


def _with_optionals(pred):
    n = len(pred)
    rng = np.random.default_rng(1)
    return replace(pred, box_iou=rng.uniform(0, 1, n), residual=rng.normal(size=(n, 9)),
                   logvar=rng.normal(size=(n, 9)))  # fmt: skip


@pytest.mark.parametrize("optionals", [False, True])
def test_predictions_csv_round_trips_every_hostile_name(tmp_path, optionals):
    preds = [_predictions(HOSTILE_NAMES), _predictions(["=x", "'y"], "synthetic/validation")]
    if optionals:
        preds = [_with_optionals(p) for p in preds]
    path = write_predictions_csv(tmp_path / "predictions.csv", preds)
    back = read_predictions_csv(path)
    assert [p.domain for p in back] == [p.domain for p in preds]
    for got, want in zip(back, preds, strict=True):
        assert got.filenames == want.filenames
        for name in ("entries", "q_pred", "t_pred", "q_gt", "t_gt", "box_iou", "residual",
                     "logvar"):  # fmt: skip
            a, b = getattr(got, name), getattr(want, name)
            assert (a is None) == (b is None) and (a is None or np.array_equal(a, b)), name


def test_predictions_csv_cells_are_inert_in_a_spreadsheet(tmp_path):
    import csv

    path = write_predictions_csv(tmp_path / "p.csv", [_predictions(HOSTILE_NAMES)])
    with path.open(newline="") as f:
        cells = [row[2] for row in list(csv.reader(f))[1:]]  # domain, boxes, filename
    assert len(cells) == len(HOSTILE_NAMES)
    assert not [c for c in cells if c[:1] in ("=", "+", "-", "@", "\t", "\r")]
    assert cells[0] == '\'=HYPERLINK("http://x")' and cells[6] == "''quoted.jpg"


@pytest.mark.parametrize(
    "array, column", [("q_pred", "qw"), ("t_gt", "tx_gt"), ("logvar", "logvar_Ux")]
)
def test_predictions_csv_refuses_non_finite_values(tmp_path, array, column):
    pred = _with_optionals(_predictions(["a.jpg", "b.jpg"]))
    getattr(pred, array)[1, 0] = math.nan
    with pytest.raises(
        UserError,
        match=rf"p.csv: refusing to write lightbox image 'b.jpg': column '{column}' is not finite",
    ):
        write_predictions_csv(tmp_path / "p.csv", [pred])
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.parametrize(
    "cell, why", [("nan", "not finite"), ("1_0", "not a number"), ("", "not a number")]
)
def test_predictions_csv_reader_is_strict(tmp_path, cell, why):
    path = write_predictions_csv(tmp_path / "p.csv", [_predictions(["a.jpg", "b.jpg"])])
    lines = path.read_text().splitlines()
    fields = lines[2].split(",")
    fields[4] = cell  # domain, boxes, filename, entry, qw
    lines[2] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match=rf"row 3: column 'qw' is {why}"):
        read_predictions_csv(path)


@pytest.mark.parametrize("entry", ["1.5", "-1"])
def test_predictions_csv_entries_are_indices(tmp_path, entry):
    path = write_predictions_csv(tmp_path / "p.csv", [_predictions(["a.jpg", "b.jpg"])])
    lines = path.read_text().splitlines()
    fields = lines[1].split(",")
    fields[3] = entry  # domain, boxes, filename, entry
    lines[1] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match=r"row 2: column 'entry' is not a label-file index"):
        read_predictions_csv(path)


def test_neutralise_and_restore_are_inverse():
    for cell in [*HOSTILE_NAMES, "'", "''", "plain"]:
        assert restore(neutralise(cell)) == cell


def test_every_csv_writer_is_registered():
    writes_csv = sorted(
        str(p.relative_to(SRC))
        for p in SRC.rglob("*.py")
        if "import csv" in p.read_text()
        or "write_submission(" in p.read_text()
        and "def write_submission" in p.read_text()
    )
    assert writes_csv == ["eval/kelvins.py", "eval/predictions.py"], (
        "a new CSV writer: add it and its reader to this module's round-trip tests"
    )


# --- through the commands ---------------------------------------------------------------


def _main(capsys, *argv: str) -> tuple[int, str]:
    from paidvit.cli import main

    code = main(list(argv))
    return code, capsys.readouterr().err


def test_submit_refuses_nan_predictions_and_score_reads_its_own_submission(tmp_path, capsys):
    names = ["=cmd.jpg", "img 2.jpg", "'q.jpg"]
    root = write_label_root(tmp_path / "root", {"lightbox": 3})
    labels = root / "lightbox" / "test.json"
    entries = json.loads(labels.read_text())
    for entry, name in zip(entries, names, strict=True):
        entry["filename"] = name
    labels.write_text(json.dumps(entries))
    records = open_speedplus(root).split("lightbox")
    q_gt = np.array([r.q_wxyz for r in records])
    pred = replace(perturbed("lightbox", q_gt, np.array([r.t_cam_obj_m for r in records]), 1),
                   filenames=names, box_source="mask")  # fmt: skip  # a label-free source
    csv_path = write_predictions_csv(tmp_path / "predictions.csv", [pred])
    sub = tmp_path / "submission.csv"
    code, err = _main(capsys, "submit", "--predictions", str(csv_path), "--out", str(sub))
    assert code == 0, err
    code, err = _main(capsys, "score", "--submission", str(sub), "--data", str(root))
    assert code == 0, err

    text = csv_path.read_text().splitlines()
    text[2] = text[2].replace(text[2].split(",")[4], "nan", 1)
    csv_path.write_text("\n".join(text) + "\n")
    code, err = _main(capsys, "submit", "--predictions", str(csv_path), "--out", str(sub))
    assert code == 2 and err.count("\n") == 1 and "column 'qw' is not finite" in err


def test_submit_refuses_a_name_the_kelvins_format_cannot_hold(tmp_path, capsys):
    own_boxes = replace(_predictions(["a,b.jpg"]), box_source="mask")  # a label-free source
    csv_path = write_predictions_csv(tmp_path / "p.csv", [own_boxes])
    code, err = _main(capsys, "submit", "--predictions", str(csv_path), "--out",
                      str(tmp_path / "s.csv"))  # fmt: skip
    assert code == 2 and err.count("\n") == 1 and "'a,b.jpg' cannot be written" in err
    assert not (tmp_path / "s.csv").exists()
