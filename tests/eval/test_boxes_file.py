"""Boxes files: validated as strictly as a submission, every problem with its line."""

from __future__ import annotations

import pytest
import torch

from paidvit.errors import UserError
from paidvit.eval.boxes_file import read_boxes_file

IMAGES = {"lightbox": ["img000001.jpg", "img000002.jpg"], "sunlamp": ["img000001.jpg"]}
SIZE = (1920, 1200)
GOOD = [
    "lightbox,img000001.jpg,800,400,1150,700",
    "lightbox,img000002.jpg,10.5,20.25,300,200",
    "sunlamp,img000001.jpg,-0.5,-0.5,1919.5,1199.5",  # the whole image is a valid box
]


def _read(tmp_path, lines: list[str], images=IMAGES):
    path = tmp_path / "boxes.csv"
    path.write_text("\n".join(lines) + "\n")
    return read_boxes_file(path, images, SIZE)


def test_a_good_file_gives_every_box(tmp_path):
    boxes = _read(tmp_path, GOOD)
    assert set(boxes) == {("lightbox", "img000001.jpg"), ("lightbox", "img000002.jpg"),
                          ("sunlamp", "img000001.jpg")}  # fmt: skip
    torch.testing.assert_close(
        boxes[("lightbox", "img000002.jpg")],
        torch.tensor([10.5, 20.25, 300.0, 200.0], dtype=torch.float64),
    )


def test_rows_of_a_domain_not_predicted_are_ignored(tmp_path):
    boxes = _read(tmp_path, GOOD, images={"lightbox": IMAGES["lightbox"]})
    assert set(boxes) == {("lightbox", "img000001.jpg"), ("lightbox", "img000002.jpg")}


def test_windows_line_ends_a_bom_and_spaces_are_accepted(tmp_path):
    path = tmp_path / "boxes.csv"
    path.write_bytes(("\ufeff" + "\r\n".join(" , ".join(line.split(",")) for line in GOOD))
                     .encode("utf-8"))  # fmt: skip
    assert len(read_boxes_file(path, IMAGES, SIZE)) == 3


MALFORMED = {
    "header": ("category,filename,x1,y1,x2,y2",
               "line 1: unexpected header line (a boxes file has no header)"),
    "fields": ("lightbox,img000001.jpg,800,400,1150",
               "line 1: malformed line: expected 6 comma-separated fields "
               "(category,filename,x1,y1,x2,y2), got 5"),
    "empty": ("", "line 1: empty line"),
    "category": ("moon,img000001.jpg,800,400,1150,700", "line 1: unknown category 'moon'"),
    "train": ("train,img000001.jpg,800,400,1150,700", "line 1: unknown category 'train'"),
    "filename": ("lightbox,,800,400,1150,700", "line 1: empty filename"),
    "text": ("lightbox,img000001.jpg,800,abc,1150,700", "line 1: field y1 is not a number: 'abc'"),
    "nan": ("lightbox,img000001.jpg,800,400,nan,700", "line 1: field x2 is not finite: 'nan'"),
    "inverted": ("lightbox,img000001.jpg,1150,400,800,700",
                 "line 1: box 1150,400,800,700 needs x1 < x2 and y1 < y2"),
    "outside right": ("lightbox,img000001.jpg,800,400,1950,700",
                      "line 1: box 800,400,1950,700 lies outside the 1920x1200 image"),
    "outside left": ("lightbox,img000001.jpg,-3,400,800,700",
                     "line 1: box -3,400,800,700 lies outside"),
}  # fmt: skip


@pytest.mark.parametrize(("line", "message"), MALFORMED.values(), ids=MALFORMED.keys())
def test_every_malformed_line_names_its_line(tmp_path, line, message):
    with pytest.raises(UserError) as info:
        _read(tmp_path, [line, *GOOD[1:]])
    text = str(info.value)
    assert text.startswith(f"{tmp_path / 'boxes.csv'}: {message}"), text
    assert "\n" not in text


def test_duplicate_extra_and_missing_rows(tmp_path):
    lines = [GOOD[0], GOOD[0], "lightbox,img999999.jpg,1,1,20,20", GOOD[2]]
    with pytest.raises(UserError) as info:
        _read(tmp_path, lines)
    text = str(info.value)
    assert text.startswith(f"{tmp_path / 'boxes.csv'}: line 2: duplicate row for "
                           "lightbox/img000001.jpg (first at line 1)")  # fmt: skip
    assert "(+2 more problem(s): line 3, missing rows)" in text


def test_missing_rows_name_the_first_image_and_its_folder(tmp_path):
    path = tmp_path / "boxes.csv"
    path.write_text(GOOD[0] + "\n" + GOOD[2] + "\n")
    with pytest.raises(UserError, match=r"missing rows: 1 lightbox image\(s\) have no line, "
                       r"first img000002.jpg \(ROOT/lightbox/images\)"):  # fmt: skip
        read_boxes_file(path, IMAGES, SIZE, folders={"lightbox": "ROOT/lightbox/images",
                                                     "sunlamp": "ROOT/sunlamp/images"})  # fmt: skip


@pytest.mark.parametrize(
    ("content", "message"),
    [(b"", r"empty file \(expected one line per image"), (b"\xff\xfe\x00", "not UTF-8 text")],
)
def test_unreadable_files(tmp_path, content, message):
    path = tmp_path / "boxes.csv"
    path.write_bytes(content)
    with pytest.raises(UserError, match=message):
        read_boxes_file(path, IMAGES, SIZE)
    with pytest.raises(UserError, match="boxes file not found"):
        read_boxes_file(tmp_path / "none.csv", IMAGES, SIZE)
