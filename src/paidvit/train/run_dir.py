"""The run folder and its logs (written by rank 0 only).

::

    RUN_DIR/config.yaml            the resolved config (what the run really used)
    RUN_DIR/run.json               package version, git SHA, command line, world size,
                                   start time, and one entry per resume
    RUN_DIR/metrics.jsonl          one JSON object a line: {"event": "train"|"val"|..., "step", ...}
    RUN_DIR/tb/                    TensorBoard scalars (tag "<event>/<name>")
    RUN_DIR/checkpoints/last.pt    the latest checkpoint (--resume continues from it)
    RUN_DIR/checkpoints/best.pt    the checkpoint with the best validation score
    RUN_DIR/skipped_samples.json   the dataset entries left out by --skip-bad
    RUN_DIR/paidvit-manifest.json  what training wrote here (the only files it removes)
    RUN_DIR/paidvit.lock           while a process writes the folder: its pid and host
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import platform
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import __version__
from ..data.checks import SKIPPED_FILE
from ..errors import UserError
from ..files import (
    FolderLock,
    Manifest,
    OutputError,
    ensure_dir,
    remove_temp_files,
    write_json,
    write_text,
)
from ..files.atomic import reason

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunDir:
    """The paths of one run folder."""

    root: Path

    @property
    def config(self) -> Path:
        return self.root / "config.yaml"

    @property
    def run_json(self) -> Path:
        return self.root / "run.json"

    @property
    def metrics(self) -> Path:
        return self.root / "metrics.jsonl"

    @property
    def tensorboard(self) -> Path:
        return self.root / "tb"

    @property
    def checkpoints(self) -> Path:
        return self.root / "checkpoints"

    @property
    def last(self) -> Path:
        return self.checkpoints / "last.pt"

    @property
    def best(self) -> Path:
        return self.checkpoints / "best.pt"

    @property
    def skipped(self) -> Path:
        return self.root / SKIPPED_FILE


RUN_FILES: tuple[str, ...] = (
    "config.yaml", "run.json", "run.json.unreadable", "metrics.jsonl", SKIPPED_FILE,
    "checkpoints/last.pt", "checkpoints/best.pt",
)  # fmt: skip
"""What training writes into a run folder (recorded in its manifest before writing)."""
RUN_PATTERNS: tuple[str, ...] = ("tb/events.out.tfevents.*",)
RUN_DIRS: tuple[str, ...] = ("checkpoints", "tb")


def lock_run_dir(run: RunDir) -> FolderLock:
    """Take the run folder's lock (one writer at a time) and remove the temporary files a
    killed checkpoint write left; raises :class:`UserError` naming the holder."""
    lock = FolderLock(run.root, "run folder").acquire()
    remove_temp_files(run.checkpoints, any_pid=True)
    return lock


def claim_run_dir(run: RunDir) -> Manifest:
    """The run folder's manifest: a new or empty folder, one of ours, or a run folder of an
    older paidvit (it has ``run.json``); :class:`UserError` for any other folder."""
    ours = run.run_json.is_file() or run.last.is_file()  # a run folder of an older paidvit
    manifest = Manifest.claim(run.root, "train", adopt=ours, what="run folder")
    manifest.add(RUN_FILES, RUN_PATTERNS, RUN_DIRS)
    return manifest


def prepare_run_dir(run: RunDir, resume: bool) -> None:
    """Check the folder for a new run or a resume; raises :class:`UserError` naming it.

    The caller holds the folder's lock (:func:`lock_run_dir`). A new run needs an empty
    (or absent) folder, or one where a run started but never wrote a checkpoint (the
    files that run wrote are then removed, nothing else). Resuming needs
    ``checkpoints/last.pt``.
    """
    if resume:
        if not run.last.is_file():
            raise UserError(f"{run.root}: no checkpoints/last.pt to resume from")
        claim_run_dir(run)
        return
    if run.last.is_file():
        raise UserError(
            f"{run.root}: holds a run with a checkpoint; continue it with --resume {run.root} "
            "or choose a new --out"
        )
    if run.run_json.is_file():
        logger.warning("%s: restarting a run that never wrote a checkpoint", run.root)
    manifest = claim_run_dir(run)
    manifest.clear()  # what an earlier attempt wrote (none in a new folder)
    manifest.add(RUN_FILES, RUN_PATTERNS, RUN_DIRS)


def clear_run_dir(run: RunDir) -> list[Path]:
    """Delete a run (``demo --fresh``): every file training wrote, nothing else.

    Takes the folder's lock for the time it takes; returns the files kept (not written
    by training). An absent folder is fine.
    """
    if not run.root.exists():
        return []
    with lock_run_dir(run):
        return claim_run_dir(run).clear()


def _read_run_info(run: RunDir) -> dict[str, Any]:
    """``run.json`` of a resumed run; an unreadable one is kept as ``run.json.unreadable``."""
    if not run.run_json.is_file():
        return {"resumes": []}
    try:
        info = json.loads(run.run_json.read_bytes())
        if isinstance(info, dict) and isinstance(info.get("resumes", []), list):
            return info
        problem = "not a run.json object"
    except (ValueError, RecursionError) as exc:
        problem = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    kept = run.run_json.with_name("run.json.unreadable")
    try:
        os.replace(run.run_json, kept)
    except OSError as exc:
        raise OutputError(kept, reason(exc), exc.errno) from None
    logger.warning("%s: unreadable (%s); kept as %s, a new run.json starts here",
                   run.run_json, problem, kept.name)  # fmt: skip
    return {"resumes": [], "previous_run_json": kept.name}


def write_run_info(
    run: RunDir, config_yaml: str, world_size: int, git_sha: str | None, resumed_step: int | None
) -> None:
    """Write ``config.yaml`` and ``run.json`` (a resume appends to ``run.json["resumes"]``)."""
    import torch

    now = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    entry = {
        "command": list(getattr(sys, "orig_argv", sys.argv)),
        "world_size": world_size,
        "time": now,
        "host": platform.node(),
        "git_sha": git_sha,
        "paidvit_version": __version__,
    }
    ensure_dir(run.checkpoints)
    if resumed_step is None:
        info = {**entry, "started_at": now, "torch_version": torch.__version__, "resumes": []}
        write_text(run.config, config_yaml)
    else:
        info = _read_run_info(run)
        info.setdefault("resumes", []).append({**entry, "step": resumed_step})
    write_json(run.run_json, info, indent=2)


def read_metrics(path: str | Path) -> tuple[list[dict[str, Any]], int]:
    """The records of a ``metrics.jsonl`` (a run folder or the file) and the number of
    malformed lines skipped (a torn last line after a kill, or a full disk)."""
    path = Path(path)
    path = path / "metrics.jsonl" if path.is_dir() else path
    if not path.is_file():
        return [], 0
    records, bad = [], 0
    for line in path.read_bytes().decode("utf-8", errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except (ValueError, RecursionError):
            record = None
        if isinstance(record, dict) and isinstance(record.get("step", 0), int):
            records.append(record)
        else:
            bad += 1
    return records, bad


def _non_finite(value: Any) -> bool:
    return isinstance(value, float) and not math.isfinite(value)


def _finite_scalars(record: dict[str, Any]) -> dict[str, float]:
    out = {}
    for key, value in record.items():
        if key in ("step", "epoch") or isinstance(value, bool):
            continue
        if isinstance(value, int | float) and math.isfinite(value):
            out[key] = float(value)
    return out


class MetricsLog:
    """JSONL log plus TensorBoard scalars; inert on ranks other than 0.

    Args:
        run: the run folder. enabled: False on non-zero ranks.
        resume_step: when resuming at this step, drop records logged after it (they
            belong to the interrupted stretch that will be redone) and purge them from
            TensorBoard.
    """

    def __init__(self, run: RunDir, enabled: bool, resume_step: int | None = None) -> None:
        self.enabled = enabled
        self._file = None
        self._tb = None
        self._path, self._failed = run.metrics, False
        self._previous_hook = None
        if not enabled:
            return
        if resume_step is not None:
            self._truncate(run.metrics, resume_step)
        self._file = open(run.metrics, "a", encoding="utf-8")  # noqa: SIM115 (closed in close())
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            logger.warning(
                "tensorboard is not installed: no TensorBoard scalars (metrics.jsonl only)"
            )
            return
        purge = None if resume_step is None else resume_step + 1
        self._previous_hook = threading.excepthook
        threading.excepthook = _quiet_event_writer
        try:  # the writer flushes its first event at once: a full disk fails here
            self._tb = SummaryWriter(str(run.tensorboard), purge_step=purge)
        except OSError as exc:
            logger.error("%s: cannot write (%s); no TensorBoard scalars in this run "
                         "(metrics.jsonl goes on)", run.tensorboard, reason(exc))  # fmt: skip

    @staticmethod
    def _truncate(path: Path, step: int) -> None:
        """Keep the records up to ``step``; drop malformed (torn) lines with a warning."""
        if not path.is_file():
            return
        records, bad = read_metrics(path)
        if bad:
            logger.warning("%s: dropped %d malformed line(s) (a write cut short)", path, bad)
        kept = [r for r in records if r.get("step", 0) <= step]
        write_text(path, "".join(json.dumps(r) + "\n" for r in kept))

    def log(self, event: str, step: int, **values: Any) -> None:
        """Append ``{"event": event, "step": step, **values}``; numbers go to TensorBoard.

        Non-finite floats are written as ``null`` (strict JSON).
        """
        if not self.enabled:
            return
        strict = {k: None if _non_finite(v) else v for k, v in values.items()}  # valid JSON
        record = {"event": event, "step": step, "time": round(time.time(), 3), **strict}
        self._append(json.dumps(record, default=str) + "\n")
        if self._tb is None:
            return
        try:
            for key, value in _finite_scalars(values).items():
                self._tb.add_scalar(f"{event}/{key}", value, step)
        except OSError as exc:  # TensorBoard's writer thread hit a full disk
            where = self._path.parent / "tb"
            logger.error("%s: cannot write (%s); no more TensorBoard scalars in this run "
                         "(metrics.jsonl goes on)", where, reason(exc))  # fmt: skip
            self._close_tb()

    def _append(self, line: str) -> None:
        """Append one line; a failed write (full disk) is logged once and training goes on.

        After a failure the next line starts on a new line, so a torn record stays one
        malformed line that readers skip.
        """
        try:
            self._file.write(("\n" if self._failed else "") + line)
            self._file.flush()
        except OSError as exc:
            if not self._failed:
                logger.error("%s: cannot write (%s); metrics are lost until it can",
                             self._path, reason(exc))  # fmt: skip
            self._failed = True
            return
        self._failed = False

    def _close_tb(self) -> None:
        tb, self._tb = self._tb, None
        with contextlib.suppress(OSError):
            tb.close()

    def close(self) -> None:
        if self._file is not None:
            with contextlib.suppress(OSError):  # a final flush on a full disk: logged before
                self._file.close()
            self._file = None
        if self._tb is not None:
            self._close_tb()
        if self._previous_hook is not None:
            threading.excepthook, self._previous_hook = self._previous_hook, None


def _quiet_event_writer(args: threading.ExceptHookArgs) -> None:
    """``threading.excepthook`` while a :class:`MetricsLog` is open: TensorBoard's writer
    thread failing on a full disk is reported by the log in one line (the exception comes
    back at the next ``add_scalar``), not as a thread traceback."""
    if type(args.thread).__name__ == "_AsyncWriterThread" and isinstance(args.exc_value, OSError):
        return
    threading.__excepthook__(args)
