"""Helpers for the reliability suite: one-line errors, real full disks, hang guards.

A full disk is a real one where the machine allows it: a tiny ``tmpfs`` mounted for the
test (root, or a user allowed to mount), filled to the last byte; a read-only mount
gives an unwritable folder even for root. Without mount rights those tests are skipped;
the fault-injection tests beside them (a failing ``fsync``/``write``) always run.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import timm  # noqa: F401  before any GL context (see tests/train/conftest.py)

from paidvit.cli import main


def one_line_error(capsys: pytest.CaptureFixture, argv: list[str], *needles: str) -> str:
    """Run ``paidvit ARGV``: exit status 2 and one ``paidvit ...: error:`` line with ``needles``."""
    capsys.readouterr()
    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    errors = [line for line in err if ": error: " in line]
    assert len(errors) == 1 and errors[0].startswith("paidvit"), err
    assert "Traceback" not in "\n".join(err), err
    assert all(n in errors[0] for n in needles), errors[0]
    return errors[0]


@contextlib.contextmanager
def no_hang(seconds: int = 20) -> Iterator[None]:
    """Fail (instead of blocking the suite forever) when the block runs longer."""

    def expire(signum, frame):
        raise TimeoutError(f"blocked for more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _mount(path: Path, options: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
        capture_output=True, timeout=10,
    )  # fmt: skip
    return result.returncode == 0


def fill(folder: Path) -> None:
    """Write into ``folder`` until its file system has no byte left."""
    for name, chunk in (("filler", 4096), ("filler2", 1)):  # then the last partial block
        with contextlib.suppress(OSError), open(folder / name, "wb", buffering=0) as f:
            while True:
                f.write(b"\0" * chunk)


@pytest.fixture
def tmpfs(tmp_path: Path) -> Iterator[Callable[..., Path]]:
    """``tmpfs(size="64k", full=False, read_only=False)`` → a freshly mounted folder."""
    mounted: list[Path] = []

    def make(size: str = "64k", full: bool = False, read_only: bool = False) -> Path:
        path = tmp_path / f"mnt{len(mounted)}"
        if not _mount(path, f"size={size}"):
            pytest.skip("cannot mount a tmpfs here (needs mount rights)")
        mounted.append(path)
        if full:
            fill(path)
        if read_only:
            subprocess.run(["mount", "-o", "remount,ro", str(path)], check=True, timeout=10)
        return path

    yield make
    for path in reversed(mounted):
        subprocess.run(["umount", "-l", str(path)], capture_output=True, timeout=10)


@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    path = tmp_path / "fifo"
    os.mkfifo(path)
    return path
