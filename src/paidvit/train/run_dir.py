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
"""

from __future__ import annotations

import json
import logging
import math
import os
import platform
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import __version__
from ..data.checks import SKIPPED_FILE
from ..errors import UserError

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


def prepare_run_dir(run: RunDir, resume: bool) -> None:
    """Check the folder for a new run or a resume; raises :class:`UserError` naming it.

    A new run needs an empty (or absent) folder, or one where a run started but never
    wrote a checkpoint (its logs are then cleared). Resuming needs ``checkpoints/last.pt``.
    """
    if resume:
        if not run.last.is_file():
            raise UserError(f"{run.root}: no checkpoints/last.pt to resume from")
        return
    if run.last.is_file():
        raise UserError(
            f"{run.root}: holds a run with a checkpoint; continue it with --resume {run.root} "
            "or choose a new --out"
        )
    if not run.root.exists() or not any(run.root.iterdir()):
        return
    if not run.run_json.is_file():
        raise UserError(
            f"{run.root}: the folder is not empty and not a paidvit run; choose a new --out"
        )
    logger.warning("%s: restarting a run that never wrote a checkpoint", run.root)
    shutil.rmtree(run.tensorboard, ignore_errors=True)
    for path in (run.metrics, run.skipped):
        path.unlink(missing_ok=True)


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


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
    run.checkpoints.mkdir(parents=True, exist_ok=True)
    if resumed_step is None:
        info = {**entry, "started_at": now, "torch_version": torch.__version__, "resumes": []}
        _write_text_atomic(run.config, config_yaml)
    else:
        info = json.loads(run.run_json.read_text()) if run.run_json.is_file() else {"resumes": []}
        info.setdefault("resumes", []).append({**entry, "step": resumed_step})
    _write_text_atomic(run.run_json, json.dumps(info, indent=2) + "\n")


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
        self._tb = SummaryWriter(str(run.tensorboard), purge_step=purge)

    @staticmethod
    def _truncate(path: Path, step: int) -> None:
        if not path.is_file():
            return
        kept = [
            line
            for line in path.read_text(encoding="utf-8").splitlines()
            if line.strip() and json.loads(line).get("step", 0) <= step
        ]
        _write_text_atomic(path, "".join(f"{line}\n" for line in kept))

    def log(self, event: str, step: int, **values: Any) -> None:
        """Append ``{"event": event, "step": step, **values}``; numbers go to TensorBoard.

        Non-finite floats are written as ``null`` (strict JSON).
        """
        if not self.enabled:
            return
        strict = {k: None if _non_finite(v) else v for k, v in values.items()}  # valid JSON
        record = {"event": event, "step": step, "time": round(time.time(), 3), **strict}
        self._file.write(json.dumps(record, default=str) + "\n")
        self._file.flush()
        if self._tb is None:
            return
        for key, value in _finite_scalars(values).items():
            self._tb.add_scalar(f"{event}/{key}", value, step)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._tb is not None:
            self._tb.close()
            self._tb = None
