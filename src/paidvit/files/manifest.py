"""What a command wrote into a folder, so that it deletes nothing else: ``paidvit-manifest.json``.

A command that may later clear or replace its own output (``synth --overwrite``, a
restarted training run, ``demo``/``lab --fresh``) first *claims* the folder: an absent or
empty folder gets a manifest naming the tool, a folder with that tool's manifest is its
own again, and anything else is refused with one line. Before writing a file the tool
records it (exact relative paths, or glob patterns such as ``tb/events.out.tfevents.*``
for names a library chooses); clearing removes exactly the recorded files that exist,
then the folders this left empty. A file the user put beside them survives, and so does
its folder.

::

    {"tool": "synth", "version": 1, "files": ["camera.json", ...], "patterns": [...],
     "dirs": ["synthetic/images", ...]}

Recorded paths that are absolute, climb out with ``..`` or resolve (through a symlink)
outside the folder are never deleted: a manifest is not trusted to point elsewhere.
"""

from __future__ import annotations

import fnmatch
import logging
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import UserError
from .atomic import TEMP_PATTERN, OutputError, ensure_dir, write_json
from .lock import LOCK_NAME, MANIFEST_NAME
from .paths import escaping_name, read_json

logger = logging.getLogger(__name__)

MANIFEST_VERSION = 1
_INFRASTRUCTURE = (MANIFEST_NAME, LOCK_NAME)
"""Names a folder may hold and still count as empty (a lock taken before the claim)."""


def folder_is_empty(folder: Path) -> bool:
    """No entries besides a lock file or a manifest (an absent folder is empty)."""
    if not folder.is_dir():
        return not os.path.lexists(folder)
    return all(name in _INFRASTRUCTURE for name in os.listdir(folder))


@dataclass
class Manifest:
    """The files one tool wrote into ``folder`` (see the module docstring).

    Attributes:
        folder: the folder. tool: the command that owns it (``"synth"``, ``"train"``, ...).
        files: relative POSIX paths. patterns: ``fnmatch`` patterns of relative paths.
        dirs: folders the tool created (removed by :meth:`clear` when left empty).
    """

    folder: Path
    tool: str
    files: list[str] = field(default_factory=list)
    patterns: list[str] = field(default_factory=list)
    dirs: list[str] = field(default_factory=list)

    @property
    def path(self) -> Path:
        return self.folder / MANIFEST_NAME

    @classmethod
    def read(cls, folder: str | Path) -> Manifest | None:
        """The folder's manifest, None when it has none; :class:`UserError` if malformed."""
        folder = Path(folder)
        if not os.path.lexists(folder / MANIFEST_NAME):
            return None
        data = read_json(folder / MANIFEST_NAME, "manifest")
        lists = ("files", "patterns", "dirs")
        ok = isinstance(data, dict) and isinstance(data.get("tool"), str) and all(
            isinstance(data.get(k, []), list) and all(isinstance(x, str) for x in data.get(k, []))
            for k in lists
        )  # fmt: skip
        if not ok:
            raise UserError(f"{folder / MANIFEST_NAME}: malformed manifest")
        return cls(folder, data["tool"], *(list(data.get(k, [])) for k in lists))

    @classmethod
    def claim(
        cls, folder: str | Path, tool: str, *, adopt: bool = False, what: str = ""
    ) -> Manifest:
        """Own ``folder`` for ``tool`` and return its manifest (written if new).

        Args:
            adopt: the caller recognised the folder as its own output of an older
                paidvit without a manifest (e.g. a run folder with ``run.json``); a
                manifest is then started.
            what: the folder's role for the refusal message (``"run folder"``).
        Raises :class:`UserError` when the folder is not empty and is not ``tool``'s.
        """
        folder = Path(folder)
        manifest = cls.read(folder)
        if manifest is not None and manifest.tool == tool:
            return manifest
        role = what or f"{tool} output folder"
        if manifest is not None:
            raise UserError(f"{folder}: holds the output of `paidvit {manifest.tool}`, not a "
                            f"{role}; choose another folder")  # fmt: skip
        if not (adopt or folder_is_empty(folder)):
            raise UserError(f"{folder}: the folder is not empty and was not written by "
                            f"`paidvit {tool}`; choose another folder")  # fmt: skip
        manifest = cls(folder, tool)
        manifest.save()
        return manifest

    def save(self) -> None:
        ensure_dir(self.folder)
        write_json(self.path, {"tool": self.tool, "version": MANIFEST_VERSION, "files": self.files,
                               "patterns": self.patterns, "dirs": self.dirs})  # fmt: skip

    def add(
        self, files: Iterable[str] = (), patterns: Iterable[str] = (), dirs: Iterable[str] = ()
    ) -> None:
        """Record files, patterns and folders before writing them; saved at once."""
        changed = False
        for recorded, new in ((self.files, files), (self.patterns, patterns), (self.dirs, dirs)):
            known = set(recorded)
            fresh = [x for x in dict.fromkeys(new) if x not in known]
            recorded.extend(fresh)
            changed = changed or bool(fresh)
        if changed:
            self.save()

    def owns(self, relative: str) -> bool:
        """Whether the relative path was recorded (exactly or by a pattern)."""
        return relative in set(self.files) or any(
            fnmatch.fnmatchcase(relative, p) for p in self.patterns
        )

    def _inside(self, relative: str) -> Path | None:
        """``folder/relative`` if it stays inside the folder (symlinks resolved), else None."""
        if not relative or escaping_name(relative):
            return None
        path = self.folder / relative
        top = Path(os.path.realpath(self.folder))
        return path if Path(os.path.realpath(path.parent)).is_relative_to(top) else None

    def _recorded_files(self) -> list[Path]:
        found = {self._inside(f) for f in self.files}
        for pattern in self.patterns:
            if self._inside(pattern) is not None:
                found.update(p for p in self.folder.glob(pattern) if self._inside(
                    p.relative_to(self.folder).as_posix()))  # fmt: skip
        found.discard(None)
        return sorted(found)  # type: ignore[arg-type]

    def clear(self) -> list[Path]:
        """Delete every recorded file that exists (and temporary files of interrupted
        writes beside them), then the folders left empty; forget them. Returns the files
        kept because the tool did not write them (they keep their folders)."""
        folders = {p for p in map(self._inside, self.dirs) if p is not None}
        for path in self._recorded_files():
            if path.is_file() or path.is_symlink():
                _unlink(path)
            folders.add(path.parent)
        for folder in sorted(folders, key=lambda p: len(p.parts), reverse=True):
            for entry in list(folder.iterdir()) if folder.is_dir() else []:
                if TEMP_PATTERN.match(entry.name) and entry.is_file():
                    _unlink(entry)
            _remove_empty_dirs(folder, self.folder)
        self.files, self.patterns, self.dirs = [], [], []
        self.save()
        kept = [p for p in self.folder.rglob("*") if p.is_file() and p.name not in _INFRASTRUCTURE]
        if kept:
            logger.info("%s: kept %d file(s) that paidvit %s did not write", self.folder,
                        len(kept), self.tool)  # fmt: skip
        return kept


def _unlink(path: Path) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        pass
    except OSError as exc:
        raise OutputError(path, f"cannot remove it: {exc.strerror}", exc.errno) from None


def _remove_empty_dirs(folder: Path, top: Path) -> None:
    """Remove ``folder`` and its empty parents below ``top`` while they are empty."""
    while folder != top and folder.is_relative_to(top):
        try:
            folder.rmdir()
        except OSError:
            return  # not empty (a user's file) or already gone
        folder = folder.parent
