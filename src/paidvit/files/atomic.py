"""Every file paidvit writes: to a temporary file beside it, fsync, then rename over it.

A reader (or a crash, a kill, a full disk) sees either the previous file or the complete
new one, never a partial file. The temporary file is ``.<name>.tmp-<pid>-<n>`` in the
target's own folder (a rename is atomic only within one file system); it is removed on
any failure, and one left behind by a SIGKILL is removed by :func:`remove_temp_files`
when the next run takes the folder (see :mod:`paidvit.files.lock`).

A failure to write (no space, quota, permission, read-only file system, a folder in the
way, ...) raises :class:`OutputError`, a :class:`~paidvit.errors.UserError` naming the
file and the reason: one line and exit status 2 in the CLI. Writers that stream through
a library (``torch.save``, ``savefig``) get a guarded file object that remembers the
``OSError`` the library may wrap into its own exception (``torch.save`` raises a
``RuntimeError`` on a full disk), so the reason is not lost.
"""

from __future__ import annotations

import contextlib
import errno
import itertools
import json
import logging
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from ..errors import UserError

logger = logging.getLogger(__name__)

TEMP_PATTERN = re.compile(r"^\..+\.tmp-(\d+)(-\d+)?$")
"""Names of temporary files (``.<name>.tmp-<pid>[-<n>]``, the older form without ``-n``)."""
_counter = itertools.count()

_REASONS = {
    errno.ENOSPC: "no space left on device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EACCES: "permission denied",
    errno.EPERM: "permission denied",
    errno.EROFS: "read-only file system",
    errno.EISDIR: "it is a folder",
    errno.ENOTDIR: "a parent is not a folder",
    errno.ENAMETOOLONG: "file name too long",
    errno.EFBIG: "file too large",
}


class OutputError(UserError):
    """A file could not be written; the message names it and the reason.

    Attributes:
        path: the file. errno: the ``OSError``'s errno (None when not known).
    """

    def __init__(self, path: Path, reason: str, errno_: int | None = None) -> None:
        super().__init__(f"{path}: cannot write ({reason})")
        self.path, self.errno = path, errno_


def reason(exc: OSError) -> str:
    """A short lower-case reason for an ``OSError`` (``"no space left on device"``)."""
    known = _REASONS.get(exc.errno or -1)
    return known or (exc.strerror or str(exc) or type(exc).__name__).lower()


def output_error(path: Path, exc: OSError) -> OutputError:
    return OutputError(path, reason(exc), exc.errno)


def temp_path(path: Path) -> Path:
    """A fresh temporary file name beside ``path`` (see :data:`TEMP_PATTERN`)."""
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{next(_counter)}")


def ensure_dir(folder: str | Path) -> Path:
    """Create ``folder`` and its parents; :class:`OutputError` naming it if impossible."""
    folder = Path(folder)
    if folder.is_dir():
        return folder
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:  # a file in the way (mkdir's exist_ok covers folders only)
        raise OutputError(folder, "a file of that name is in the way", errno.EEXIST) from None
    except OSError as exc:
        raise output_error(folder, exc) from None
    return folder


class GuardedFile:
    """A binary file whose ``write`` remembers the first ``OSError`` (see module docs)."""

    def __init__(self, raw: IO[bytes]) -> None:
        self.raw = raw
        self.error: OSError | None = None

    def write(self, data: Any) -> int:
        try:
            return self.raw.write(data)
        except OSError as exc:
            self.error = self.error or exc
            raise

    def flush(self) -> None:
        try:
            self.raw.flush()
        except OSError as exc:
            self.error = self.error or exc
            raise

    def __getattr__(self, name: str) -> Any:  # seek, tell, fileno, ... of the real file
        return getattr(self.raw, name)


def fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (best effort: not every file system allows it)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _open_temp(path: Path) -> tuple[Path, IO[bytes]]:
    ensure_dir(path.parent)
    if path.is_dir():
        raise OutputError(path, "it is a folder", errno.EISDIR)
    tmp = temp_path(path)
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # mode minus umask
    except OSError as exc:
        raise output_error(path, exc) from None
    with contextlib.suppress(OSError):
        os.chmod(fd, path.stat().st_mode & 0o7777)  # keep the mode of the file replaced
    return tmp, os.fdopen(fd, "wb")


def _commit(tmp: Path, path: Path, durable: bool = True) -> None:
    os.replace(tmp, path)
    if durable:
        fsync_dir(path.parent)


@contextlib.contextmanager
def atomic_output(path: str | Path, durable: bool = True) -> Iterator[GuardedFile]:
    """A binary file object whose content replaces ``path`` when the block ends normally.

    On an exception (or a full disk at the final flush and fsync) ``path`` is left as it
    was and the temporary file is removed. Raises :class:`OutputError` when the failure
    was the file system's (an ``OSError`` in the block or one a library wrapped: compute
    first, then write in the block); other exceptions pass through. ``durable=False``
    skips the two fsyncs (still atomic for readers and on a crash of the process, not on
    a power loss): for the thousands of images of a dataset whose label files, written
    last and durably, say when it is complete.
    """
    path = Path(path)
    tmp, raw = _open_temp(path)
    guarded = GuardedFile(raw)
    try:
        yield guarded
    except BaseException as exc:
        _discard(tmp, raw)
        cause = guarded.error or (exc if isinstance(exc, OSError) else None)
        if cause is not None and not isinstance(exc, OutputError):
            raise output_error(path, cause) from None  # also what a library wrapped
        raise
    try:
        raw.flush()
        if durable:
            os.fsync(raw.fileno())
        raw.close()
        _commit(tmp, path, durable)
    except OSError as exc:
        _discard(tmp, raw)
        raise output_error(path, exc) from None


def _discard(tmp: Path, raw: IO[bytes]) -> None:
    with contextlib.suppress(OSError):
        raw.close()
    with contextlib.suppress(OSError):
        tmp.unlink()


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path (an empty file) that replaces ``path`` when the block ends normally.

    For writers that need a path rather than a file object (NumPy memory maps; call
    :func:`preallocate` once the file has its size, and flush before the block ends).
    On an exception the temporary file is removed and ``path`` left as it was.
    """
    path = Path(path)
    tmp, raw = _open_temp(path)
    raw.close()
    try:
        yield tmp
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    try:
        _fsync_file(tmp)
        _commit(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise output_error(path, exc) from None


def preallocate(path: Path, target: Path | None = None) -> None:
    """Allocate the disk blocks of ``path`` up to its size (``posix_fallocate``).

    A sparse file written through a memory map dies of SIGBUS when the disk fills;
    allocated up front, a full disk is an :class:`OutputError` (naming ``target``, the
    file being written, when ``path`` is its temporary file) before any data is written.
    """
    try:
        fd = os.open(path, os.O_RDWR)
        try:
            size = os.fstat(fd).st_size
            if size:
                os.posix_fallocate(fd, 0, size)
        finally:
            os.close(fd)
    except OSError as exc:
        if exc.errno in (errno.EOPNOTSUPP, errno.ENOSYS):
            return  # this file system cannot allocate ahead; nothing better to do
        raise output_error(target or path, exc) from None


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_bytes(path: str | Path, data: bytes, durable: bool = True) -> Path:
    """Atomically replace ``path`` with ``data``; returns the path."""
    with atomic_output(path, durable) as f:
        f.write(data)
    return Path(path)


def write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Atomically replace ``path`` with ``text``; returns the path."""
    return write_bytes(path, text.encode(encoding))


def write_json(path: str | Path, data: Any, indent: int | None = 1, **kwargs: Any) -> Path:
    """Atomically write ``data`` as JSON (a final newline); ``kwargs`` go to ``json.dumps``."""
    return write_text(path, json.dumps(data, indent=indent, **kwargs) + "\n")


IMAGE_SUFFIXES: tuple[str, ...] = (".png", ".jpg", ".jpeg")
"""Extensions of the images paidvit writes (OpenCV encoders)."""


def check_image_suffix(path: str | Path, option: str = "--out") -> Path:
    """``path`` if its extension is one of :data:`IMAGE_SUFFIXES`; :class:`UserError` otherwise."""
    path = Path(path)
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        suffix = path.suffix or "(none)"
        raise UserError(f"{option} {path}: unsupported image extension {suffix!r}; "
                        f"use {', '.join(IMAGE_SUFFIXES)}")  # fmt: skip
    return path


def write_image(path: str | Path, image: Any, params: tuple[int, ...] | list[int] = ()) -> Path:
    """Encode ``image`` (uint8 grey or BGR, as ``cv2.imwrite``) by the file's extension and
    write it atomically; returns the path."""
    import cv2

    path = check_image_suffix(path, option="image")
    ok, encoded = cv2.imencode(path.suffix.lower(), image, list(params))
    if not ok:
        raise UserError(f"{path}: OpenCV could not encode the image")
    return write_bytes(path, encoded.tobytes())


def pid_alive(pid: int) -> bool:
    """Whether a process of that pid runs on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_temp_files(folder: str | Path, *, any_pid: bool = False) -> list[Path]:
    """Remove the temporary files a killed writer left in ``folder`` (not recursive).

    By default only those of processes no longer running on this host; ``any_pid`` for a
    folder this process holds the lock of (no other paidvit writer can be in it).
    Returns what was removed.
    """
    folder = Path(folder)
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        match = TEMP_PATTERN.match(entry.name)
        if match is None or not entry.is_file(follow_symlinks=False):
            continue
        pid = int(match[1])
        if any_pid or (pid != os.getpid() and not pid_alive(pid)):
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    if removed:
        logger.info("%s: removed %d temporary file(s) of an interrupted write", folder,
                    len(removed))  # fmt: skip
    return removed
