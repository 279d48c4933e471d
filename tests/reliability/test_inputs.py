"""Inputs: no FIFO or device is ever opened, no file outside the dataset root is read
unless asked, no YAML expands without bound, no count runs unbounded, no cache unpickles."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

from paidvit.cli import main
from paidvit.data import check_dataset, open_speedplus
from paidvit.errors import UserError
from paidvit.files import ALLOW_OUTSIDE_ROOT_ENV
from tests.reliability.conftest import no_hang, one_line_error

CONFIGS = os.path.join(os.path.dirname(__file__), "..", "..", "configs")


@pytest.fixture
def root(speedplus_mini, tmp_path):
    dst = tmp_path / "root"
    shutil.copytree(speedplus_mini, dst)
    return dst


def _problems(root, split="lightbox", **kwargs):
    return [p.message for p in check_dataset(root, [split], **kwargs).problems]


# --- FIFOs and other non-regular files ------------------------------------------------


def test_a_fifo_as_image_or_mask_is_a_problem_not_a_hang(root):
    image = root / "lightbox" / "images" / "img000001.jpg"
    mask = root / "lightbox" / "masks" / "img000002.png"
    for path in (image, mask):
        path.unlink()
        os.mkfifo(path)
    with no_hang():
        problems = _problems(root)
        headers = _problems(root, decode=False)
    assert problems == headers
    assert len(problems) == 2 and all("a FIFO, not a regular file" in p for p in problems)


def test_training_refuses_a_fifo_image_at_once(capsys, root, tmp_path):
    image = root / "synthetic" / "images" / "img000001.jpg"
    image.unlink()
    os.mkfifo(image)
    from tests.train.conftest import train_args

    with no_hang(60):
        one_line_error(capsys, train_args(root, tmp_path / "run"), "a FIFO", "img000001.jpg")


@pytest.mark.parametrize(
    "where", ["lightbox/test.json", "camera.json"], ids=["label-file", "camera-json"]
)
def test_a_fifo_as_a_json_input(capsys, root, where):
    (root / where).unlink()
    os.mkfifo(root / where)
    with no_hang():
        assert main(["data", "check", str(root)]) == 1
    assert "a FIFO, not a regular file" in capsys.readouterr().out


def test_fifos_given_on_the_command_line(capsys, fifo, speedplus_mini, tmp_path):
    cases = [
        (["config", "show", str(fifo)], "config"),
        (
            [
                "evaluate",
                "--checkpoint",
                str(fifo),
                "--data",
                str(speedplus_mini),
                "--out",
                str(tmp_path / "e"),
            ],
            "evaluate",
        ),  # fmt: skip
        (["score", "--submission", str(fifo), "--data", str(speedplus_mini)], "score"),
        (["submit", "--predictions", str(fifo), "--out", str(tmp_path / "s.csv")], "submit"),
        (
            ["predict", str(fifo), "--checkpoint", str(fifo), "--out", str(tmp_path / "p")],
            "predict",
        ),  # fmt: skip
        (["export", "--checkpoint", str(fifo), "--out", str(tmp_path / "m.onnx")], "export"),
    ]
    for argv, _ in cases:
        with no_hang():
            one_line_error(capsys, argv, "a FIFO, not a regular file")


# --- label file names leading outside the root ------------------------------------------


def _rename_entry(root, index, filename):
    path = root / "lightbox" / "test.json"
    labels = json.loads(path.read_text())
    labels[index]["filename"] = filename
    path.write_text(json.dumps(labels))


def test_names_leading_outside_the_root_are_refused(root, tmp_path):
    secret = tmp_path / "secret.jpg"
    shutil.copy(root / "lightbox" / "images" / "img000001.jpg", secret)
    _rename_entry(root, 0, str(secret))  # absolute
    _rename_entry(root, 1, "../../../secret.jpg")  # climbs out
    link = root / "lightbox" / "images" / "img000003.jpg"
    link.unlink()
    os.symlink(secret, link)  # a symlink pointing out
    problems = _problems(root)
    assert sum("leads outside the dataset root" in p for p in problems) == 2
    assert sum("outside the dataset root" in p and "resolves to" in p for p in problems) == 1
    assert all("--allow-outside-root" in p for p in problems)
    with pytest.raises(UserError, match="leads outside the dataset root"):
        open_speedplus(root).split("lightbox")


def test_the_opt_in_reads_them(root, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv(ALLOW_OUTSIDE_ROOT_ENV, raising=False)  # restored unset afterwards
    secret = tmp_path / "secret.jpg"
    shutil.copy(root / "lightbox" / "images" / "img000001.jpg", secret)
    _rename_entry(root, 0, str(secret))
    assert main(["data", "check", str(root), "--splits", "lightbox"]) == 1
    assert main(["--allow-outside-root", "data", "check", str(root), "--splits", "lightbox"]) == 0
    assert os.environ[ALLOW_OUTSIDE_ROOT_ENV] == "1"  # the flag sets it for workers and ranks
    monkeypatch.setenv(ALLOW_OUTSIDE_ROOT_ENV, "0")
    assert not check_dataset(root, ["lightbox"]).ok
    monkeypatch.setenv(ALLOW_OUTSIDE_ROOT_ENV, "1")
    assert check_dataset(root, ["lightbox"]).ok
    assert open_speedplus(root, allow_outside_root=False).read_split("lightbox")[1]


def test_a_symlinked_folder_inside_the_root_is_fine(root):
    images = root / "lightbox" / "images"
    images.rename(root / "lightbox" / "images_real")
    os.symlink("images_real", images)
    assert _problems(root) == []


# --- YAML -------------------------------------------------------------------------------


BILLION_LAUGHS = "\n".join(
    ["a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    + [
        f"{n}: &{n} [{', '.join(['*' + p] * 9)}]"
        for p, n in zip("abcdefgh", "bcdefghi", strict=True)
    ]
)


@pytest.mark.parametrize(
    "text, needle",
    [
        (BILLION_LAUGHS, "more than 100000 nodes"),
        ("train: &x {epochs: *x}", "a recursive alias"),
        ("train: " + "[" * 5000 + "]" * 5000, "nested more than 64 deep"),
        ("train: {epochs: 3}\n" + "#" * (1 << 20), "larger than 1 MiB"),
    ],
    ids=["billion-laughs", "recursive", "deep", "huge"],
)
def test_yaml_bombs_are_refused_quickly(capsys, tmp_path, text, needle):
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    with no_hang(10):
        one_line_error(capsys, ["config", "show", str(path)], needle)


def test_ordinary_anchors_still_work(capsys, tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("train: &t {epochs: 3}\neval: {batch_size: 4}\n")
    assert main(["config", "show", str(path)]) == 0


# --- counts -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["data", "show", "ROOT", "--n", "100000000", "--out", "g.png"], "--n: must be in 1..256"),
        (["data", "check", "ROOT", "--workers", "100000"], "--workers: must be in 1..256"),
        (["data", "cache", "ROOT", "--out", "c", "--size", "1000000"], "--size: must be in"),
        (
            ["evaluate", "--checkpoint", "c", "--data", "d", "--out", "o", "--batch-size", "0"],
            "--batch-size: must be in 1..4096",
        ),  # fmt: skip
        (["demo", "--steps", "10000000000"], "--steps: must be in"),
        (["synth", "OUT", "--train", "1000000000"], "--train must be at most 1000000"),
        (["synth", "OUT", "--workers", "99999"], "--workers must be at most 256"),
        (["synth", "sheet", "ROOT", "--n", "100000"], "--n must be at most 64"),
    ],
)
def test_counts_are_bounded(capsys, argv, needle, tmp_path):
    argv = [a.replace("ROOT", str(tmp_path)) for a in argv]
    with no_hang(10):
        one_line_error(capsys, argv, needle)


# --- crop caches --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cache(speedplus_mini, tmp_path_factory):
    out = tmp_path_factory.mktemp("cache") / "cache"
    assert main(["data", "cache", str(speedplus_mini), "--out", str(out), "--size", "64",
                 "--splits", "train"]) == 0  # fmt: skip
    return out


def _object_array(path):
    np.save(path, np.array([{"x": 1}], dtype=object), allow_pickle=True)


@pytest.mark.parametrize(
    "corrupt, needle",
    [
        (lambda c: (c / "meta.json").write_text("{"), "malformed JSON"),
        (
            lambda c: (c / "meta.json").write_text('{"version": 1, "size": "big"}'),
            "malformed cache meta file",
        ),  # fmt: skip
        (
            lambda c: (c / "synthetic_train" / "index.json").write_text('{"a": 1}'),
            "expected a JSON list",
        ),  # fmt: skip
        (
            lambda c: (c / "synthetic_train" / "index.json").write_text('[{"filename": 3}]'),
            "entry 0: field 'filename'",
        ),  # fmt: skip
        (lambda c: os.truncate(c / "synthetic_train" / "images.npy", 1000), "mmap length"),
        (lambda c: _object_array(c / "synthetic_train" / "masks.npy"), "Python objects in dtype"),
        (
            lambda c: np.save(c / "synthetic_train" / "thumbs.npy", np.zeros((12, 2, 2))),
            "must be uint8",
        ),  # fmt: skip
        (
            lambda c: np.save(
                c / "synthetic_train" / "images.npy", np.zeros((3, 64, 64), np.uint8)
            ),
            "shape (3, 64, 64), expected (12, 64, 64)",
        ),  # fmt: skip
    ],
    ids=[
        "meta-json",
        "meta-types",
        "index-type",
        "entry-type",
        "truncated",
        "pickled",
        "dtype",
        "shape",
    ],  # fmt: skip
)
def test_malformed_caches_are_one_line(capsys, cache, speedplus_mini, tmp_path, corrupt, needle):
    copy = tmp_path / "cache"
    shutil.copytree(cache, copy)
    corrupt(copy)
    one_line_error(capsys, ["data", "show", str(speedplus_mini), "--cache", str(copy), "--n", "1",
                            "--out", str(tmp_path / "g.png")], needle)  # fmt: skip


def test_a_good_cache_still_reads(cache, speedplus_mini, tmp_path):
    assert main(["data", "show", str(speedplus_mini), "--cache", str(cache), "--n", "1",
                 "--out", str(tmp_path / "g.png")]) == 0  # fmt: skip
