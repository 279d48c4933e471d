"""``paidvit predict``: outputs, folders, and one-line messages for user mistakes."""

from __future__ import annotations

import json
import re

import cv2
import numpy as np
import pytest
import torch

from paidvit.cli import main

W, H = 1920, 1200


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    """A folder with a 1920×1200 8-bit grey PNG (the SPEED+ camera's size)."""
    folder = tmp_path_factory.mktemp("images")
    gray = np.zeros((H, W), np.uint8)
    gray[400:700, 800:1150] = 180
    cv2.imwrite(str(folder / "a.png"), gray)
    return folder


def _run(capsys, *argv) -> tuple[int, str, str]:
    code = main(["predict", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_one_image_with_a_box(tiny_ckpt, images, tmp_path, capsys):
    code, out, _ = _run(
        capsys,
        images / "a.png",
        "--checkpoint",
        tiny_ckpt,
        "--bbox",
        "800,400,1150,700",
        "--out",
        tmp_path,
    )
    assert code == 0 and "q_wxyz" in out
    record = json.loads((tmp_path / "a.json").read_text())
    assert record["box_source"] == "user" and record["box"] == [800, 400, 1150, 700]
    assert len(record["q_wxyz"]) == 4 and len(record["t_cam_obj_m"]) == 3
    assert set(record["sigma"]) == {"Ux", "Uy", "Uz", *(f"r6d_{i}" for i in range(6))}
    assert {"decode", "pass2", "recovery", "total"} <= set(record["timings_ms"])
    overlay = cv2.imread(str(tmp_path / "a_overlay.png"))
    assert overlay.shape == (H, W, 3)
    # Something was drawn in colour on the grey picture.
    assert (overlay[..., 0] != overlay[..., 2]).sum() > 1000


def test_tta_is_recorded_and_checked(tiny_ckpt, images, tmp_path, capsys):
    argv = (images / "a.png", "--checkpoint", tiny_ckpt, "--bbox", "800,400,1150,700")
    code, _, _ = _run(capsys, *argv, "--tta", 4, "--no-overlay", "--out", tmp_path / "four")
    assert code == 0 and json.loads((tmp_path / "four" / "a.json").read_text())["tta"] == 4
    code, _, err = _run(capsys, *argv, "--tta", 65, "--out", tmp_path / "bad")
    assert code == 2 and "argument --tta: must be in 1..64, got 65" in err


def _other_version(tiny_ckpt, tmp_path):
    ckpt = torch.load(tiny_ckpt, weights_only=True)
    ckpt.update(version=99, paidvit_version="9.0.0")
    path = tmp_path / "future.pt"
    torch.save(ckpt, path)
    return path


@pytest.mark.parametrize(
    "case, message",
    [
        ("unreadable", "junk.jpg: unreadable image"),
        ("missing_image", "nope.png: no such file"),
        ("missing_camera", "camera.json: file not found"),
        ("box_outside", "outside the 1920x1200 image"),
        ("bad_box", "--bbox expects x1,y1,x2,y2"),
        ("other_version", "checkpoint format 99 written by paidvit 9.0.0"),
        ("not_a_checkpoint", "x.pt: not a paidvit checkpoint"),
        ("text_file", "notes.pt: not a readable paidvit checkpoint"),
        ("wrong_size", "320x200 but the default SPEED\\+ camera"),
        ("no_mask_head", "no mask head.*--bbox"),
    ],
)
def test_user_mistakes_give_one_line(case, message, tiny_ckpt, g0_ckpt, images, tmp_path, capsys):
    image, ckpt, extra = images / "a.png", tiny_ckpt, []
    if case == "unreadable":
        image = tmp_path / "junk.jpg"
        image.write_bytes(b"\xff\xd8 not really a jpeg")
    elif case == "missing_image":
        image = tmp_path / "nope.png"
    elif case == "missing_camera":
        extra = ["--camera", tmp_path / "camera.json"]
    elif case == "box_outside":
        extra = ["--bbox", "1800,100,2100,400"]
    elif case == "bad_box":
        extra = ["--bbox", "1,2,3"]
    elif case == "other_version":
        ckpt = _other_version(tiny_ckpt, tmp_path)
    elif case == "not_a_checkpoint":
        ckpt = tmp_path / "x.pt"
        torch.save({"state_dict": {}}, ckpt)
    elif case == "text_file":
        ckpt = tmp_path / "notes.pt"
        ckpt.write_text("hello")
    elif case == "wrong_size":
        image = tmp_path / "small.png"
        cv2.imwrite(str(image), np.zeros((200, 320), np.uint8))
    elif case == "no_mask_head":
        ckpt = g0_ckpt
    code, _, err = _run(capsys, image, "--checkpoint", ckpt, "--out", tmp_path / "out", *extra)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("paidvit predict: error: "), err
    assert re.search(message, lines[0]), lines[0]


def test_a_synthetic_speedplus_folder_with_its_camera(tiny_ckpt, speedplus_mini, tmp_path, capsys):
    folder = speedplus_mini / "lightbox" / "images"
    camera = speedplus_mini / "camera.json"
    code, out, _ = _run(
        capsys,
        folder,
        "--checkpoint",
        tiny_ckpt,
        "--out",
        tmp_path,
        "--camera",
        camera,
        "--no-overlay",
    )
    n = len(list(folder.glob("*.jpg")))
    assert code == 0 and f"wrote {n} prediction(s)" in out
    records = [json.loads(p.read_text()) for p in sorted(tmp_path.glob("*.json"))]
    assert len(records) == n and all(r["image_size"] == [320, 200] for r in records)
    assert all(r["box_source"] == "mask" for r in records)
    assert {"pass1", "mask_to_box", "pass2"} <= set(records[0]["timings_ms"])
    assert not list(tmp_path.glob("*.png"))


def test_refine_runs_the_refinement_and_is_checked(tiny_ckpt, speedplus_mini, tmp_path, capsys):
    image = sorted((speedplus_mini / "lightbox" / "images").glob("*.jpg"))[0]
    argv = (image, "--checkpoint", tiny_ckpt, "--camera", speedplus_mini / "camera.json",
            "--no-overlay")  # fmt: skip
    code, _, _ = _run(capsys, *argv, "--refine", 2, "--out", tmp_path / "two")
    record = json.loads(next((tmp_path / "two").glob("*.json")).read_text())
    assert code == 0 and record["box_source"] == "mask" and "refine" in record["timings_ms"]
    code, _, err = _run(capsys, *argv, "--refine", 11, "--out", tmp_path / "bad")
    assert code == 2 and "argument --refine: must be in 0..10, got 11" in err
