"""The one write helper: complete new file or intact old one, never a partial file."""

from __future__ import annotations

import errno
import json
import os

import numpy as np
import pytest
import torch

from paidvit.files import (
    OutputError,
    atomic_output,
    atomic_path,
    preallocate,
    remove_temp_files,
    write_bytes,
    write_image,
    write_json,
    write_text,
)
from paidvit.files.atomic import TEMP_PATTERN
from paidvit.train.checkpoint import atomic_save
from tests.reliability.conftest import fill


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_writes_replace_the_file_and_leave_no_temporary(tmp_path):
    path = tmp_path / "sub" / "a.json"
    write_json(path, {"x": 1})
    write_json(path, {"x": 2})
    assert json.loads(path.read_text()) == {"x": 2} and _names(path.parent) == ["a.json"]


def test_a_failure_in_the_block_keeps_the_old_file(tmp_path):
    path = write_text(tmp_path / "a.txt", "good")
    with pytest.raises(ValueError), atomic_output(path) as f:
        f.write(b"half")
        raise ValueError("the producer failed")
    assert path.read_text() == "good" and _names(tmp_path) == ["a.txt"]


def test_an_oserror_while_writing_is_one_line_naming_the_file(tmp_path, monkeypatch):
    path = write_text(tmp_path / "a.csv", "good")

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)  # what NFS reports at fsync on a full disk
    with pytest.raises(OutputError, match=r"a\.csv: cannot write \(no space left on device\)"):
        write_text(path, "new and longer")
    assert path.read_text() == "good" and _names(tmp_path) == ["a.csv"]


def test_a_real_full_disk_keeps_the_previous_submission(tmpfs):
    disk = tmpfs("64k")
    path = write_text(disk / "submission.csv", "lightbox,img1.jpg,1,0,0,0,0,0,5\n")
    fill(disk)
    with pytest.raises(OutputError, match="no space left on device"):
        write_text(path, "x" * 200_000)
    assert path.read_text().startswith("lightbox,img1.jpg") and not [
        n for n in _names(disk) if TEMP_PATTERN.match(n)
    ]


def test_torch_save_on_a_full_disk_names_the_reason(tmpfs):
    """``torch.save`` turns ENOSPC into a RuntimeError without a reason; the guard keeps it."""
    disk = tmpfs("256k")
    atomic_save({"w": torch.zeros(10)}, disk / "last.pt")
    with pytest.raises(OutputError, match=r"last\.pt: cannot write \(no space left on device\)"):
        atomic_save({"w": torch.zeros(200_000)}, disk / "last.pt")
    assert torch.load(disk / "last.pt", weights_only=True)["w"].numel() == 10
    assert _names(disk) == ["last.pt"]


def test_folders_in_the_way_and_files_as_parents(tmp_path):
    (tmp_path / "dir").mkdir()
    with pytest.raises(OutputError, match="it is a folder"):
        write_text(tmp_path / "dir", "x")
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="in the way"):
        write_text(tmp_path / "file" / "a.txt", "x")


def test_read_only_file_system(tmpfs):
    disk = tmpfs("64k", read_only=True)
    with pytest.raises(OutputError, match="read-only file system"):
        write_text(disk / "a.txt", "x")


def test_the_mode_of_a_replaced_file_is_kept(tmp_path):
    path = write_text(tmp_path / "a.txt", "x")
    path.chmod(0o640)
    write_text(path, "y")
    assert path.stat().st_mode & 0o777 == 0o640


def test_images_are_encoded_by_extension_and_refused_otherwise(tmp_path):
    image = np.zeros((8, 8), np.uint8)
    assert write_image(tmp_path / "a.png", image).read_bytes()[:4] == b"\x89PNG"
    assert write_image(tmp_path / "a.JPG", image).read_bytes()[:2] == b"\xff\xd8"
    with pytest.raises(Exception, match=r"unsupported image extension '\.xyz'"):
        write_image(tmp_path / "a.xyz", image)


def test_memory_maps_are_preallocated_so_a_full_disk_is_an_error_not_sigbus(tmpfs):
    disk = tmpfs("64k")
    with pytest.raises(OutputError, match="no space left"):
        with atomic_path(disk / "images.npy") as tmp:
            np.lib.format.open_memmap(tmp, "w+", np.uint8, (1, 512, 512))  # sparse: fits
            preallocate(tmp, disk / "images.npy")
    assert _names(disk) == []


def test_temporary_files_of_dead_writers_are_removed(tmp_path):
    dead = tmp_path / ".last.pt.tmp-999999999-0"  # no such pid
    old_style = tmp_path / ".best.pt.tmp-999999998"
    mine = tmp_path / f".x.tmp-{os.getpid()}-7"
    for p in (dead, old_style, mine, tmp_path / "keep.tmp-1"):
        p.write_bytes(b"partial")
    assert sorted(p.name for p in remove_temp_files(tmp_path)) == [old_style.name, dead.name]
    assert _names(tmp_path) == sorted([mine.name, "keep.tmp-1"])
    assert [p.name for p in remove_temp_files(tmp_path, any_pid=True)] == [mine.name]


def test_bytes_are_written_exactly(tmp_path):
    data = bytes(range(256)) * 100
    assert write_bytes(tmp_path / "b.bin", data, durable=False).read_bytes() == data
