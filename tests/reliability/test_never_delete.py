"""Nothing the tool did not write is ever deleted: synth --overwrite, demo/lab, manifests."""

from __future__ import annotations

import json
import os
import shutil

import pytest

from paidvit.cli import main
from paidvit.demo.pipeline import RunOptions, _claim_out
from paidvit.errors import UserError
from paidvit.files import MANIFEST_NAME, Manifest
from tests.reliability.conftest import one_line_error

TINY = ["--train", "2", "--val", "1", "--lightbox", "1", "--sunlamp", "1", "--size", "64x40",
        "--quiet", "--no-sheet"]  # fmt: skip


def _tree(root):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


def test_a_real_speedplus_root_is_never_overwritten(capsys, speedplus_mini, tmp_path):
    real = tmp_path / "speedplusv2"
    shutil.copytree(speedplus_mini, real)
    (real / MANIFEST_NAME).unlink()  # as downloaded from ESA: no synth manifest
    before = _tree(real)
    one_line_error(capsys, ["synth", str(real), *TINY, "--overwrite"],
                   "did not write", "never overwritten")  # fmt: skip
    assert _tree(real) == before


def test_overwrite_removes_only_the_files_synth_recorded(capsys, tmp_path):
    out = tmp_path / "ds"
    assert main(["synth", str(out), *TINY]) == 0
    (out / "synthetic" / "images" / "my_real_image.jpg").write_bytes(b"jpeg")
    (out / "notes").mkdir()
    (out / "notes" / "todo.txt").write_text("keep me")
    (out / "lightbox" / "test.json").unlink()  # a file synth wrote, gone already: fine
    smaller = ["--train", "1", *TINY[2:], "--overwrite", "--seed", "5"]
    assert main(["synth", str(out), *smaller]) == 0
    files = _tree(out)
    assert "synthetic/images/my_real_image.jpg" in files and "notes/todo.txt" in files
    assert "synthetic/images/img000002.jpg" in files  # validation image of the new set
    assert "synthetic/images/img000003.jpg" not in files  # the old set's validation image
    assert json.loads((out / "synthetic" / "train.json").read_text())[0]["filename"] == (
        "img000001.jpg"
    )


def test_an_interrupted_generation_can_be_overwritten(capsys, tmp_path, monkeypatch):
    from paidvit.synth import dataset

    def crash(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(dataset, "_run", crash)
    assert main(["synth", str(tmp_path / "ds"), *TINY]) == 130
    monkeypatch.undo()
    assert (tmp_path / "ds" / MANIFEST_NAME).exists()
    one_line_error(capsys, ["synth", str(tmp_path / "ds"), *TINY], "pass --overwrite")
    assert main(["synth", str(tmp_path / "ds"), *TINY, "--overwrite"]) == 0


def test_a_manifest_cannot_delete_outside_its_folder(tmp_path):
    outside = tmp_path / "precious.txt"
    outside.write_text("x")
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "file.jpg").write_text("y")
    folder = tmp_path / "ds"
    folder.mkdir()
    os.symlink(tmp_path / "elsewhere", folder / "images")
    manifest = Manifest(
        folder,
        "synth",
        files=["../precious.txt", str(outside), "images/file.jpg"],
        patterns=["../*.txt"],
    )
    manifest.save()  # fmt: skip
    Manifest.read(folder).clear()
    assert outside.read_text() == "x" and (tmp_path / "elsewhere" / "file.jpg").exists()


def test_claim_rules(tmp_path):
    Manifest.claim(tmp_path / "new", "synth")  # absent: claimed
    (tmp_path / "lock_only").mkdir()
    (tmp_path / "lock_only" / "paidvit.lock").write_text("")
    Manifest.claim(tmp_path / "lock_only", "synth")  # a lock file alone counts as empty
    with pytest.raises(UserError, match="holds the output of `paidvit synth`"):
        Manifest.claim(tmp_path / "new", "train")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "x").write_text("")
    with pytest.raises(UserError, match="not empty and was not written by `paidvit train`"):
        Manifest.claim(tmp_path / "foreign", "train")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / MANIFEST_NAME).write_text('{"tool": 3}')
    with pytest.raises(UserError, match="malformed manifest"):
        Manifest.read(tmp_path / "bad")


def test_demo_refuses_a_foreign_folder_and_keeps_user_files_on_fresh(tmp_path):
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / "photo.jpg").write_bytes(b"x")
    with pytest.raises(UserError, match="not empty and was not written by `paidvit demo`"):
        _claim_out(RunOptions(out=foreign), "demo")
    assert sorted(os.listdir(foreign)) == ["photo.jpg"]
    out = tmp_path / "demo"
    run = out / "run"
    (run / "checkpoints").mkdir(parents=True)
    for name in ("run.json", "config.yaml", "metrics.jsonl", "checkpoints/last.pt"):
        (run / name).write_text("x")
    (run / "my_notes.md").write_text("keep")
    (out / "summary.json").write_text("{}")  # an older paidvit's demo folder: adopted
    with _claim_out(RunOptions(out=out, fresh=True), "demo") as lock:
        assert lock.held
    assert _tree(run) == ["my_notes.md", "paidvit-manifest.json"]


def test_demo_runs_one_at_a_time(tmp_path):
    with _claim_out(RunOptions(out=tmp_path / "demo"), "demo"):
        with pytest.raises(UserError, match="demo folder in use by pid"):
            _claim_out(RunOptions(out=tmp_path / "demo"), "demo")


def test_an_older_demo_dataset_is_adopted_from_its_stamp(tmp_path):
    """A demo dataset generated before manifests existed: its stamp names the counts, so
    a new spec replaces exactly its files (and a user's file beside them survives)."""
    from paidvit.demo.dataset import STAMP_NAME, _adopt_legacy
    from paidvit.demo.recipes import DatasetSpec

    spec = DatasetSpec(n_train=2, n_val=1, n_lightbox=1, n_sunlamp=1, size=(64, 40), seed=0)
    root = tmp_path / "data"
    assert main(["synth", str(root), *TINY]) == 0
    (root / MANIFEST_NAME).unlink()  # as an older paidvit left it
    (root / STAMP_NAME).write_text(json.dumps(spec.to_dict()))
    (root / "lightbox" / "images" / "mine.jpg").write_bytes(b"x")
    _adopt_legacy(root)
    manifest = Manifest.read(root)
    assert "synthetic/images/img000003.jpg" in manifest.files and STAMP_NAME in manifest.files
    manifest.clear()
    assert _tree(root) == ["lightbox/images/mine.jpg", MANIFEST_NAME]


@pytest.mark.parametrize("command", ["demo", "lab"])
def test_demo_and_lab_refuse_a_foreign_out_in_one_line(capsys, tmp_path, command):
    (tmp_path / "photo.jpg").write_bytes(b"x")
    one_line_error(capsys, [command, "--smoke", "--out", str(tmp_path), "--no-progress"],
                   f"not empty and was not written by `paidvit {command}`")  # fmt: skip
    assert sorted(os.listdir(tmp_path)) == ["photo.jpg"]
