"""``paidvit synth``: a dataset and a contact sheet; bad input is one line and exit 2."""

from __future__ import annotations

import json

import cv2
import pytest

from paidvit.cli import main
from paidvit.synth.cli import parse_size

TINY = ["--train", "2", "--val", "1", "--lightbox", "1", "--sunlamp", "1", "--size", "96x60",
        "--workers", "1", "--quiet"]  # fmt: skip


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    return err


def test_generates_a_dataset_summary_and_contact_sheet(tmp_path, capsys):
    out = tmp_path / "mini"
    assert main(["synth", str(out), *TINY]) == 0
    text = capsys.readouterr().out
    assert "wrote 5 images" in text and "images/s" in text and "shadowed fg" in text
    for domain in ("synthetic", "lightbox", "sunlamp"):
        assert domain in text
    sheet = cv2.imread(str(out / "contact_sheet.png"))
    assert sheet is not None and sheet.shape[0] > 3 * 60
    assert len(json.loads((out / "synthetic/train.json").read_text())) == 2


def test_sheet_command_draws_any_root(speedplus_mini, tmp_path, capsys):
    png = tmp_path / "sheet.png"
    args = ["synth", "sheet", str(speedplus_mini), "--out", str(png), "--n", "3", "--width", "100"]
    assert main(args) == 0
    sheet = cv2.imread(str(png))
    assert sheet.shape[1] == 3 * 100 + 2 * 4  # three thumbnails per row and two gaps
    assert sheet.shape[0] == 3 * round(200 * 100 / 320) + 2 * 4  # three domains
    assert str(png) in capsys.readouterr().out


def test_corridor_option_writes_corridor_poses(tmp_path):
    out = tmp_path / "corridor"
    assert main(["synth", str(out), *TINY, "--corridor", "--no-sheet"]) == 0
    assert not (out / "contact_sheet.png").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--size", "640-400"], "--size must look like WIDTHxHEIGHT"),
        (["--size", "8x8"], "image size must be WxH with 32..8192 px"),
        (["--train", "-3"], "--train must be a non-negative integer"),
        (["--sunlamp", "many"], "--sunlamp must be a non-negative integer"),
        (["--workers", "0"], "--workers must be at least 1"),
        (
            ["--train", "0", "--val", "0", "--lightbox", "0", "--sunlamp", "0"],
            "nothing to generate",
        ),
    ],
)
def test_bad_options_are_one_line_errors(tmp_path, capsys, args, message):
    assert main(["synth", str(tmp_path / "x"), *TINY, *args]) == 2
    assert message in _error_line(capsys)
    assert not (tmp_path / "x").exists() or not any((tmp_path / "x").iterdir())


def test_refuses_to_overwrite_a_dataset_unless_asked(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["synth", str(out), *TINY, "--no-sheet"]) == 0
    capsys.readouterr()
    first = (out / "lightbox/images/img000001.jpg").read_bytes()
    assert main(["synth", str(out), *TINY, "--seed", "3"]) == 2
    assert "already holds a dataset; pass --overwrite" in _error_line(capsys)
    assert main(["synth", str(out), *TINY, "--seed", "3", "--overwrite", "--no-sheet"]) == 0
    assert (out / "lightbox/images/img000001.jpg").read_bytes() != first


def test_refuses_a_non_empty_folder_that_is_no_dataset(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["synth", str(tmp_path), *TINY, "--overwrite"]) == 2
    assert "not empty and holds no dataset" in _error_line(capsys)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_unwritable_output_is_one_line_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["synth", str(blocker / "sub"), *TINY]) == 2
    assert f"{blocker} is a file, not a folder" in _error_line(capsys)
    assert main(["synth", str(blocker), *TINY]) == 2
    assert "exists and is not a folder" in _error_line(capsys)


def test_sheet_errors(tmp_path, capsys):
    assert main(["synth", "sheet"]) == 2
    assert "needs the dataset ROOT" in _error_line(capsys)
    assert main(["synth", "sheet", str(tmp_path / "nowhere")]) == 2
    assert "dataset root not found" in _error_line(capsys)
    assert main(["synth", str(tmp_path / "a"), str(tmp_path / "b")]) == 2
    assert "unexpected argument" in _error_line(capsys)


def test_parse_size():
    assert parse_size("640x400") == (640, 400) and parse_size(" 32X48 ") == (32, 48)
