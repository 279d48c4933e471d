"""Checks on the paths a command is given, before anything is opened or computed.

* Inputs: :func:`regular_file` — the file exists and is a regular file (a FIFO, a device
  or a socket would block a reader or stream forever), optionally inside a dataset root;
  :func:`read_json` reads one such file.
* Dataset roots: a label file names images relative to its folder; a name that is
  absolute, climbs out with ``..`` (:func:`escaping_name`) or resolves through a symlink
  to a place outside the root (:func:`regular_file` with ``root``) is refused unless the
  user opts in (:func:`outside_root_allowed`: ``paidvit --allow-outside-root`` or
  ``PAIDVIT_ALLOW_OUTSIDE_ROOT=1``).
* Outputs: :func:`check_output_file` and :func:`check_output_dir` refuse, with one line,
  a path that is a folder (or a file), a parent that is not writable and an
  unsupported extension — before hours of work, not after.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Iterable
from pathlib import Path, PurePosixPath

from ..errors import UserError
from .atomic import reason

ALLOW_OUTSIDE_ROOT_ENV = "PAIDVIT_ALLOW_OUTSIDE_ROOT"
"""Set to 1 to read label file names that lead outside the dataset root."""
OPT_IN_HINT = f"pass `paidvit --allow-outside-root` or set {ALLOW_OUTSIDE_ROOT_ENV}=1 to allow it"

_KINDS = (
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


def outside_root_allowed() -> bool:
    """Whether the user opted in to dataset files outside the dataset root."""
    return os.environ.get(ALLOW_OUTSIDE_ROOT_ENV, "").strip().lower() not in ("", "0", "false")


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def regular_file(
    path: str | Path, what: str = "file", *, missing: str | None = None, root: Path | None = None
) -> Path:
    """``path`` if it is a regular file (symlinks followed); :class:`UserError` otherwise.

    Args:
        what: what the file is, for the messages (``"image"``, ``"label file"``).
        missing: the message when it does not exist (default ``"<what> not found"``).
        root: the resolved dataset root the file must lie in (symlinks resolved), unless
            :func:`outside_root_allowed`; None skips this check.
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        raise UserError(f"{path}: {missing or f'{what} not found'}") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read the {what} ({reason(exc)})") from None
    if stat.S_ISDIR(mode):
        raise UserError(f"{path}: is a folder, not {'an' if what[0] in 'aeiou' else 'a'} {what}")
    if not stat.S_ISREG(mode):
        raise UserError(f"{path}: {_kind(mode)}, not a regular file; refusing to read it")
    if root is not None and not outside_root_allowed():
        real = Path(os.path.realpath(path))
        if not real.is_relative_to(root):
            raise UserError(
                f"{path}: resolves to {real}, outside the dataset root {root}; {OPT_IN_HINT}"
            )
    return path


def escaping_name(name: str) -> bool:
    """Whether a label file's file name is absolute or climbs out with ``..``."""
    pure = PurePosixPath(name.replace("\\", "/"))
    return pure.is_absolute() or ".." in pure.parts


def read_json(path: str | Path, what: str = "file") -> object:
    """Parse a JSON file after :func:`regular_file`; :class:`UserError` if malformed."""
    path = regular_file(path, what, missing="file not found")
    try:
        return json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: malformed JSON: {exc}") from None
    except RecursionError:
        raise UserError(f"{path}: malformed JSON: nested too deeply") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read the {what} ({reason(exc)})") from None


def _existing_ancestor(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(".")


def _check_writable_folder(path: Path, folder: Path, option: str) -> None:
    """``folder`` (to be created as needed) must be reachable and writable."""
    ancestor = _existing_ancestor(folder.absolute())
    if not ancestor.is_dir():
        raise UserError(f"{option} {path}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        why = "read-only file system" if _read_only(ancestor) else "permission denied"
        raise UserError(f"{option} {path}: cannot write in {ancestor} ({why})")


def _read_only(folder: Path) -> bool:
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def check_output_file(
    path: str | Path, *, suffixes: Iterable[str] | None = None, option: str = "--out"
) -> Path:
    """Refuse an output file that cannot be written, before the work that produces it.

    Refused: an unsupported extension (``suffixes``, lower case with the dot), an
    existing folder or non-regular file (e.g. a device) at ``path``, and a parent that
    is a file or not writable. Missing parent folders are fine (they are created).
    """
    path = Path(path)
    allowed = tuple(suffixes or ())
    if allowed and path.suffix.lower() not in allowed:
        raise UserError(f"{option} {path}: unsupported extension {path.suffix or '(none)'!r}; "
                        f"use one of {', '.join(allowed)}")  # fmt: skip
    if path.is_dir():
        raise UserError(f"{option} {path}: is a folder; give a file name")
    if os.path.lexists(path) and not path.is_file():
        raise UserError(f"{option} {path}: exists and is not a regular file")
    _check_writable_folder(path, path.parent, option)
    return path


def check_output_dir(path: str | Path, *, option: str = "--out") -> Path:
    """Refuse an output folder that is a file or cannot be created or written."""
    path = Path(path)
    if os.path.lexists(path) and not path.is_dir():
        raise UserError(f"{option} {path}: is a file, not a folder")
    _check_writable_folder(path, path, option)
    return path
