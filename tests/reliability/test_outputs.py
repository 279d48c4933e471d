"""Every command's output path: a file or folder in the way, a file as parent, a read-only
or full disk, a bad image extension → one line naming it, exit status 2, nothing partial."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from paidvit.cli import main
from paidvit.files.atomic import TEMP_PATTERN
from tests.inference.checkpoints import write_checkpoint
from tests.reliability.conftest import fill, one_line_error

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.fixture(scope="module")
def assets(speedplus_mini, tmp_path_factory) -> dict[str, Path]:
    """A tiny checkpoint, an evaluation folder (metrics.json, predictions.csv), a submission."""
    folder = tmp_path_factory.mktemp("assets")
    ckpt = write_checkpoint(folder / "tiny.pt", "g3.yaml")
    evaluation = folder / "eval"
    assert main(["evaluate", "--checkpoint", str(ckpt), "--data", str(speedplus_mini),
                 "--out", str(evaluation), "--no-report", *FAST]) == 0  # fmt: skip
    submission = folder / "submission.csv"
    assert main(["submit", "--predictions", str(evaluation / "predictions.csv"),
                 "--out", str(submission)]) == 0  # fmt: skip
    return {"ckpt": ckpt, "eval": evaluation, "submission": submission, "data": speedplus_mini}


FAST = ["--no-progress", "--device", "cpu", "--workers", "0"]
Command = Callable[[dict[str, Path], Path], list[str]]
DIR_COMMANDS: dict[str, Command] = {
    "synth": lambda a, out: [
        "synth",
        str(out),
        "--train",
        "1",
        "--val",
        "0",
        "--lightbox",
        "0",
        "--sunlamp",
        "0",
        "--size",
        "64x40",
        "--quiet",
    ],  # fmt: skip
    "data-cache": lambda a, out: [
        "data",
        "cache",
        str(a["data"]),
        "--out",
        str(out),
        "--size",
        "32",
        "--splits",
        "lightbox",
    ],  # fmt: skip
    "train": lambda a, out: [
        "train",
        "--config",
        str(CONFIGS / "tiny.yaml"),
        "--data",
        str(a["data"]),
        "--out",
        str(out),
    ],  # fmt: skip
    "evaluate": lambda a, out: [
        "evaluate",
        "--checkpoint",
        str(a["ckpt"]),
        "--data",
        str(a["data"]),
        "--out",
        str(out),
        "--no-report",
        *FAST,
    ],  # fmt: skip
    "score": lambda a, out: [
        "score",
        "--submission",
        str(a["submission"]),
        "--data",
        str(a["data"]),
        "--out",
        str(out),
    ],  # fmt: skip
    "report": lambda a, out: [
        "report",
        "--eval",
        str(a["eval"]),
        "--out",
        str(out),
        "--no-gradcam",
        *FAST,
    ],  # fmt: skip
    "predict": lambda a, out: [
        "predict",
        str(a["data"] / "lightbox" / "images" / "img000001.jpg"),
        "--checkpoint",
        str(a["ckpt"]),
        "--out",
        str(out),
        "--camera",
        str(a["data"] / "camera.json"),
        "--device",
        "cpu",
    ],  # fmt: skip
    "adapt": lambda a, out: [
        "adapt",
        "--checkpoint",
        str(a["ckpt"]),
        "--data",
        str(a["data"]),
        "--domain",
        "lightbox",
        "--out",
        str(out),
        "--images",
        "2",
        "--steps",
        "1",
        "--set",
        "adapt.batch_size=1",
        "--no-progress",
        "--device",
        "cpu",
    ],  # fmt: skip
    "demo": lambda a, out: ["demo", "--smoke", "--out", str(out), "--no-progress"],
    "lab": lambda a, out: ["lab", "--smoke", "--out", str(out), "--no-progress"],
    "ablate": lambda a, out: [
        "ablate",
        "--configs",
        str(CONFIGS / "g0.yaml"),
        "--data",
        str(a["data"]),
        "--out",
        str(out),
    ],  # fmt: skip
}
FILE_COMMANDS: dict[str, Command] = {
    "submit": lambda a, out: [
        "submit",
        "--predictions",
        str(a["eval"] / "predictions.csv"),
        "--out",
        str(out),
    ],  # fmt: skip
    "export": lambda a, out: ["export", "--checkpoint", str(a["ckpt"]), "--out", str(out)],
    "data-show": lambda a, out: [
        "data",
        "show",
        str(a["data"]),
        "--config",
        str(CONFIGS / "tiny.yaml"),
        "--n",
        "1",
        "--out",
        str(out),
    ],  # fmt: skip
    "synth-sheet": lambda a, out: ["synth", "sheet", str(a["data"]), "--out", str(out)],
}
FILE_NAMES = {"submit": "sub.csv", "export": "m.onnx", "data-show": "g.png", "synth-sheet": "s.png"}
FULL_DISK = [n for n in DIR_COMMANDS if n != "ablate"] + list(FILE_COMMANDS)
"""ablate reaches its first write only after training a stage: its path checks are tested."""


def _argv(name: str, assets: dict[str, Path], out: Path) -> list[str]:
    return {**DIR_COMMANDS, **FILE_COMMANDS}[name](assets, out)


def _target(name: str, folder: Path) -> Path:
    return folder / FILE_NAMES.get(name, "out")


@pytest.mark.parametrize("name", list(DIR_COMMANDS))
def test_an_output_folder_that_is_a_file(capsys, tmp_path, assets, name):
    out = tmp_path / "out"
    out.write_text("my file")
    one_line_error(capsys, _argv(name, assets, out), str(out))
    assert out.read_text() == "my file"


@pytest.mark.parametrize("name", list(FILE_COMMANDS))
def test_an_output_file_that_is_a_folder(capsys, tmp_path, assets, name):
    out = tmp_path / FILE_NAMES[name]
    out.mkdir()
    one_line_error(capsys, _argv(name, assets, out), str(out), "is a folder")


@pytest.mark.parametrize("name", [*DIR_COMMANDS, *FILE_COMMANDS])
def test_a_parent_that_is_a_file(capsys, tmp_path, assets, name):
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    one_line_error(capsys, _argv(name, assets, _target(name, blocker / "sub")), str(blocker))


@pytest.mark.parametrize("name", [*DIR_COMMANDS, *FILE_COMMANDS])
def test_a_read_only_file_system(capsys, tmpfs, assets, name):
    disk = tmpfs("64k", read_only=True)
    one_line_error(capsys, _argv(name, assets, _target(name, disk)), "read-only file system")


@pytest.mark.parametrize("name", FULL_DISK)
def test_a_full_disk(capsys, tmpfs, assets, name):
    disk = tmpfs("64k")
    work = disk / "work"  # an empty output folder on a disk with no byte left
    work.mkdir()
    fill(disk)
    one_line_error(capsys, _argv(name, assets, _target(name, work)), "no space left on device")
    leftovers = [p for p in disk.rglob("*") if TEMP_PATTERN.match(p.name)]
    assert leftovers == []


@pytest.mark.parametrize("name", ["data-show", "synth-sheet"])
def test_an_unsupported_image_extension(capsys, tmp_path, assets, name):
    out = tmp_path / "grid.gif"
    one_line_error(capsys, _argv(name, assets, out), "unsupported extension '.gif'")
    assert not out.exists()


def test_a_full_disk_keeps_the_previous_submission(capsys, tmpfs, assets):
    disk = tmpfs("64k")
    good = assets["submission"].read_bytes()
    (disk / "sub.csv").write_bytes(good)
    fill(disk)
    one_line_error(capsys, _argv("submit", assets, disk / "sub.csv"), "no space left")
    assert (disk / "sub.csv").read_bytes() == good
