"""Validation: every kind of broken input is reported with its file and entry."""

from __future__ import annotations

import json
import math
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from paidvit.cli import main
from paidvit.data import check_dataset, filter_records, open_speedplus, prepare_records
from paidvit.data.checks import SKIPPED_FILE
from paidvit.errors import UserError


def _edit_labels(root: Path, fn: Callable[[list[dict]], None], split: str = "train") -> None:
    path = root / "synthetic" / f"{split}.json"
    entries = json.loads(path.read_text())
    fn(entries)
    path.write_text(json.dumps(entries))


def _set(entry: int, key: str, value: object) -> Callable[[Path], None]:
    def corrupt(root: Path) -> None:
        _edit_labels(root, lambda e: e[entry].__setitem__(key, value))

    return corrupt


def _truncate_image(root: Path) -> None:
    path = root / "synthetic" / "images" / "img000003.jpg"
    path.write_bytes(path.read_bytes()[:600])


def _garbage_image(root: Path) -> None:
    (root / "synthetic" / "images" / "img000003.jpg").write_bytes(b"not a jpeg at all")


def _remove_image(root: Path) -> None:
    (root / "synthetic" / "images" / "img000003.jpg").unlink()


def _small_mask(root: Path) -> None:
    cv2.imwrite(str(root / "synthetic" / "masks" / "img000003.png"), np.zeros((20, 30), np.uint8))


def _empty_mask(root: Path) -> None:
    path = root / "synthetic" / "masks" / "img000003.png"
    shape = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE).shape
    cv2.imwrite(str(path), np.zeros(shape, np.uint8))


def _duplicate(root: Path) -> None:
    _edit_labels(root, lambda e: e[2].__setitem__("filename", e[1]["filename"]))


def _q(scale: float, value: float | None = None) -> Callable[[Path], None]:
    def corrupt(root: Path) -> None:
        def fn(entries: list[dict]) -> None:
            q = [v * scale for v in entries[2]["q_vbs2tango_true"]]
            entries[2]["q_vbs2tango_true"] = q if value is None else [value, *q[1:]]

        _edit_labels(root, fn)

    return corrupt


CASES = {
    "missing image": (_remove_image, 2, r"img000003.jpg: file missing"),
    "truncated image": (_truncate_image, 2, r"corrupt JPEG \(Premature end of JPEG file\)"),
    "garbage image": (_garbage_image, 2, r"unreadable image"),
    "non-finite quaternion": (_q(1.0, math.nan), 2, r"non-finite quaternion"),
    "non-unit quaternion": (_q(1.5), 2, r"non-unit quaternion \(norm 1\.5\)"),
    "behind the camera": (_set(2, "r_Vo2To_vbs_true", [0.1, 0.2, -8.0]), 2,
                          r"translation behind the camera \(z = -8 m\)"),
    "keypoints behind": (_set(2, "r_Vo2To_vbs_true", [0.0, 0.0, 0.3]), 2,
                         r"keypoints behind the camera"),
    "box outside": (_set(2, "r_Vo2To_vbs_true", [60.0, 0.0, 8.0]), 2,
                    r"box outside the image \(projected keypoints\)"),
    "duplicate": (_duplicate, 2, r"duplicate file name \(also entry 1\)"),
    "mask size": (_small_mask, 2, r"mask size is 30x20, image is 320x200"),
    "empty mask": (_empty_mask, 2, r"box outside the image \(empty mask\)"),
    "missing key": (_set(2, "r_Vo2To_vbs_true", "far"), 2, r"r_Vo2To_vbs_true must be a list"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_bad_input_gives_its_message(broken_copy: Path, case: str) -> None:
    corrupt, entry, message = CASES[case]
    corrupt(broken_copy)
    report = check_dataset(broken_copy, ["train"])
    assert [p.entry for p in report.problems] == [entry], report.summary()
    problem = report.problems[0]
    assert problem.split == "synthetic/train"
    assert problem.file.endswith("synthetic/train.json")
    assert re.search(message, str(problem)), str(problem)
    assert f"entry {entry}" in str(problem)


def test_malformed_json_names_the_file(broken_copy: Path) -> None:
    (broken_copy / "lightbox" / "test.json").write_text('[{"filename": ')
    report = check_dataset(broken_copy)
    assert len(report.problems) == 1
    assert "lightbox/test.json: malformed JSON" in str(report.problems[0])
    assert report.entries["synthetic/train"] == 12


def test_clean_generator_output(mini) -> None:
    report = check_dataset(mini)
    assert report.ok, report.summary()
    assert report.entries == {"synthetic/train": 12, "synthetic/validation": 6, "lightbox": 6,
                              "sunlamp": 6}  # fmt: skip
    assert report.summary().endswith("clean: 4 splits, 30 entries")


def test_headers_only_still_sees_missing_and_behind(broken_copy: Path) -> None:
    _remove_image(broken_copy)
    _set(5, "r_Vo2To_vbs_true", [0.0, 0.0, -1.0])(broken_copy)
    truncated = broken_copy / "synthetic" / "images" / "img000005.jpg"
    truncated.write_bytes(truncated.read_bytes()[:600])
    report = check_dataset(broken_copy, ["train"], decode=False)
    assert sorted(p.entry for p in report.problems) == [2, 5]  # the truncated file needs decode
    assert sorted(p.entry for p in check_dataset(broken_copy, ["train"]).problems) == [2, 4, 5]


def test_prepare_records_refuses_or_skips_and_writes(broken_copy: Path, tmp_path: Path) -> None:
    (broken_copy / "synthetic" / "images" / "img000006.jpg").unlink()
    _duplicate(broken_copy)
    root = open_speedplus(broken_copy)
    with pytest.raises(UserError, match=r"entry 2.*2 problems in synthetic/train.*--skip-bad"):
        prepare_records(root, "train", skip_bad=False)
    run = tmp_path / "run"
    kept = prepare_records(root, "train", skip_bad=True, run_dir=run)
    assert [r.entry for r in kept] == [0, 1, 3, 4, *range(6, 12)]
    skipped = json.loads((run / SKIPPED_FILE).read_text())
    assert [(s["entry"], s["filename"]) for s in skipped["skipped"]] == [
        (2, "img000002.jpg"), (5, "img000006.jpg")]  # fmt: skip
    report = check_dataset(root, ["train"])
    assert filter_records(root.split("train"), report) == kept


def test_cli_check_summary_and_exit_codes(mini, broken_copy: Path, capsys) -> None:
    assert main(["data", "check", str(mini.root)]) == 0
    assert "clean: 4 splits, 30 entries" in capsys.readouterr().out
    _remove_image(broken_copy)
    assert main(["data", "check", str(broken_copy), "--splits", "train"]) == 1
    out = capsys.readouterr().out
    assert "train.json: entry 2 (img000003.jpg): image:" in out and "1 problems" in out
    assert main(["data", "check", str(broken_copy / "nope")]) == 2
    assert "dataset root not found" in capsys.readouterr().err


def test_check_reports_the_mask_coverage_of_every_split(mini, broken_copy: Path, capsys) -> None:
    assert check_dataset(mini).masks == {"synthetic/train": 12, "synthetic/validation": 6,
                                         "lightbox": 6, "sunlamp": 6}  # fmt: skip
    shutil.rmtree(broken_copy / "lightbox" / "masks")  # as in the SPEED+ download
    train_masks = sorted((broken_copy / "synthetic" / "masks").iterdir())
    for path in train_masks[:9]:  # the first 9 masks of synthetic/ are 9 training images
        path.unlink()
    assert main(["data", "check", str(broken_copy)]) == 0  # coverage is a report, not a problem
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()[1:5]}
    assert lines["synthetic/train"].endswith("masks: 3 of 12 (partial)")
    assert lines["synthetic/validation"].endswith("masks: all 6")
    assert lines["lightbox"].endswith("masks: none")
    assert lines["sunlamp"].endswith("masks: all 6")
