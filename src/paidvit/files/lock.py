"""One writer per output folder: ``FOLDER/paidvit.lock``.

A command that writes a run folder (``train``, ``demo``, ``lab``, ``synth``) holds the
folder's lock for as long as it writes; a second one is refused at once with one line
naming the holder (pid, host, start time, command). The lock is an advisory ``flock`` on
the lock file, which the kernel releases when the holder exits in any way (SIGKILL
included): a stale lock file never blocks the next run. Where the file system has no
``flock`` (some Lustre and NFS mounts), the file's content decides: a holder on this
host whose pid is gone, or an earlier run of the same SLURM job (a requeue keeps
``SLURM_JOB_ID``), is stale and taken over; any other holder refuses.

Under torchrun only rank 0 takes the lock (its verdict is broadcast by the caller).
Taking a lock also removes the temporary files a killed writer left in the folder; a
folder the lock created and that holds nothing but its manifest when the lock is released
(a command that failed at its start) is removed again.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import logging
import os
import platform
import sys
import time
from pathlib import Path
from types import TracebackType

from ..errors import UserError
from .atomic import ensure_dir, pid_alive, reason, remove_temp_files

logger = logging.getLogger(__name__)

LOCK_NAME = "paidvit.lock"
MANIFEST_NAME = "paidvit-manifest.json"
"""See :mod:`paidvit.files.manifest`."""
_NO_FLOCK = (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL)


def _holder_info() -> dict[str, object]:
    return {
        "pid": os.getpid(),
        "host": platform.node(),
        "since": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "command": " ".join(getattr(sys, "orig_argv", sys.argv)),
        "slurm_job_id": os.environ.get("SLURM_JOB_ID"),
    }


def _read_holder(path: Path) -> dict[str, object]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def describe_holder(holder: dict[str, object]) -> str:
    """``pid 123 on host-a since 2025-01-01T10:00:00+0000 (paidvit train ...)``."""
    if not holder.get("pid"):
        return "another process (its lock file is being written)"
    text = f"pid {holder['pid']} on {holder.get('host', '?')}"
    if holder.get("since"):
        text += f" since {holder['since']}"
    return f"{text} ({holder['command']})" if holder.get("command") else text


def _pid_running(pid: object) -> bool:
    return isinstance(pid, int) and pid > 0 and pid_alive(pid)


def _remove_if_unused(folder: Path) -> None:
    """Remove a folder that holds nothing but a manifest (nothing was written in it)."""
    with contextlib.suppress(OSError):
        if set(os.listdir(folder)) <= {MANIFEST_NAME}:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(folder / MANIFEST_NAME)
            os.rmdir(folder)


def holder_is_stale(holder: dict[str, object]) -> bool:
    """Without ``flock``: whether a recorded holder can no longer be writing."""
    job = os.environ.get("SLURM_JOB_ID")
    if job and holder.get("slurm_job_id") == job:
        return True  # an earlier run of this requeued job
    return holder.get("host") == platform.node() and not _pid_running(holder.get("pid"))


class FolderLock:
    """The lock of one output folder; a context manager (see the module docstring).

    Args:
        folder: the folder (created if missing). what: its kind, for the message.
    """

    def __init__(self, folder: str | Path, what: str = "folder") -> None:
        self.folder, self.what = Path(folder), what
        self.path = self.folder / LOCK_NAME
        self._fd: int | None = None
        self._created = False

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> FolderLock:
        """Take the lock or raise :class:`UserError` naming the holder; idempotent."""
        if self._fd is not None:
            return self
        self._created = not os.path.lexists(self.folder)
        ensure_dir(self.folder)
        for _ in range(20):  # retried only when the file changed under us
            fd = self._open()
            try:
                locked = self._flock(fd)
            except BaseException:
                os.close(fd)
                raise
            if locked and self._same_file(fd):
                self._fd = fd
                self._write_info(fd)
                remove_temp_files(self.folder, any_pid=True)
                return self
            os.close(fd)
        raise UserError(f"{self.folder}: could not take {self.path} (it keeps changing)")

    def _open(self) -> int:
        try:
            return os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise UserError(f"{self.path}: cannot create the lock file ({reason(exc)})") from None

    def _refuse(self, holder: dict[str, object]) -> UserError:
        return UserError(
            f"{self.folder}: {self.what} in use by {describe_holder(holder)}; wait for it to "
            "finish, stop it, or choose another folder"
        )

    def _flock(self, fd: int) -> bool:
        """True when locked; False to retry; raises when another process holds it."""
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            raise self._refuse(_read_holder(self.path)) from None
        except OSError as exc:
            if exc.errno not in _NO_FLOCK:
                raise UserError(f"{self.path}: cannot lock ({reason(exc)})") from None
        holder = _read_holder(self.path)  # no flock on this file system: the content decides
        if holder and holder.get("pid") != os.getpid() and not holder_is_stale(holder):
            raise self._refuse(holder)
        if holder:
            logger.warning("%s: taking over the stale lock of %s", self.folder,
                           describe_holder(holder))  # fmt: skip
        return True

    def _same_file(self, fd: int) -> bool:
        """The locked file is still the one at ``self.path`` (a releaser may have unlinked it)."""
        try:
            return os.fstat(fd).st_ino == os.stat(self.path).st_ino
        except FileNotFoundError:
            return False

    def _write_info(self, fd: int) -> None:
        data = (json.dumps(_holder_info()) + "\n").encode()
        with contextlib.suppress(OSError):  # the lock holds even if the note cannot be written
            os.ftruncate(fd, 0)
            os.pwrite(fd, data, 0)

    def release(self) -> None:
        """Give the lock up and remove the lock file; idempotent."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        with contextlib.suppress(OSError):
            if self._same_file(fd):
                os.unlink(self.path)
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
        if self._created:
            _remove_if_unused(self.folder)

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.release()
