"""Reading a SPEED+ root: camera key spellings, label keys, mask names, splits."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from paidvit.constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS
from paidvit.data import open_speedplus, read_camera
from paidvit.errors import UserError


def _write(path: Path, data: object) -> Path:
    path.write_text(json.dumps(data))
    return path


def test_camera_both_key_spellings(tmp_path: Path) -> None:
    new = {"Nu": 1920, "Nv": 1200, "cameraMatrix": SPEEDPLUS_CAMERA_MATRIX,
           "distCoeffs": SPEEDPLUS_DIST_COEFFS}  # fmt: skip
    old = {"Nu": 1920, "Nv": 1200, "K": SPEEDPLUS_CAMERA_MATRIX,
           "dist_coeffs": [SPEEDPLUS_DIST_COEFFS]}  # fmt: skip
    a, b = (
        read_camera(_write(tmp_path / "a.json", new)),
        read_camera(_write(tmp_path / "b.json", old)),
    )
    assert a.image_size == b.image_size == (1920, 1200)
    torch.testing.assert_close(a.K, torch.tensor(SPEEDPLUS_CAMERA_MATRIX, dtype=torch.float64))
    torch.testing.assert_close(a.dist, b.dist)
    assert a.K.dtype == a.dist.dtype == torch.float64 and a.dist.shape == (5,)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"cameraMatrix": None}, "no 'cameraMatrix'"),
        ({"Nu": None}, "missing key 'Nu'"),
        ({"distCoeffs": [0.1, 0.2]}, "'distCoeffs' must hold 5"),
        ({"cameraMatrix": [[1, 0], [0, 1]]}, "3x3"),
    ],
)
def test_bad_camera_names_the_key(tmp_path: Path, change: dict, message: str) -> None:
    data = {"Nu": 1920, "Nv": 1200, "cameraMatrix": SPEEDPLUS_CAMERA_MATRIX,
            "distCoeffs": SPEEDPLUS_DIST_COEFFS}  # fmt: skip
    data.update(change)
    data = {k: v for k, v in data.items() if v is not None}
    path = _write(tmp_path / "camera.json", data)
    with pytest.raises(UserError, match=message) as info:
        read_camera(path)
    assert str(path) in str(info.value)


def test_splits_aliases_and_records(mini) -> None:
    assert mini.available_splits() == ["synthetic/train", "synthetic/validation", "lightbox",
                                       "sunlamp"]  # fmt: skip
    train = mini.split("train")
    assert train == mini.split("synthetic/train") and len(train) == 12
    lightbox = mini.split("lightbox")
    assert lightbox[0].filename == "img000001.jpg" == train[0].filename  # names repeat
    assert lightbox[0].image_path != train[0].image_path
    assert all(r.image_path.is_file() and r.mask_path is not None and r.mask_path.is_file()
               for r in train)  # fmt: skip
    assert [r.entry for r in train] == list(range(12))
    with pytest.raises(UserError, match="unknown split 'test'"):
        mini.split("test")


def test_old_label_keys_and_mask_named_like_the_image(broken_copy: Path) -> None:
    labels = broken_copy / "synthetic" / "train.json"
    entries = json.loads(labels.read_text())
    for e in entries:
        e["q_vbs2tango"], e["r_Vo2To_vbs"] = e.pop("q_vbs2tango_true"), e.pop("r_Vo2To_vbs_true")
    labels.write_text(json.dumps(entries))
    masks = broken_copy / "synthetic" / "masks"
    (masks / "img000001.png").rename(masks / "img000001.jpg")  # the image's own file name
    (masks / "img000002.png").unlink()
    records = open_speedplus(broken_copy).split("train")
    assert records[0].q_wxyz == tuple(entries[0]["q_vbs2tango"])
    assert records[0].mask_path == masks / "img000001.jpg"
    assert records[1].mask_path is None and records[2].mask_path == masks / "img000003.png"


def test_unparseable_entries_refuse_split(broken_copy: Path) -> None:
    labels = broken_copy / "synthetic" / "train.json"
    entries = json.loads(labels.read_text())
    entries[3]["q_vbs2tango_true"] = [1, 0, 0]
    labels.write_text(json.dumps(entries))
    root = open_speedplus(broken_copy)
    records, problems = root.read_split("train")
    assert len(records) == 11 and problems[0].entry == 3
    with pytest.raises(UserError, match=r"train.json: entry 3: q_vbs2tango_true must be a list"):
        root.split("train")


def test_missing_root_and_camera(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="dataset root not found"):
        open_speedplus(tmp_path / "nope")
    with pytest.raises(UserError, match="camera.json: file not found"):
        open_speedplus(tmp_path)
