"""Train, resume or reuse one run folder, so that re-running a demo or lab command continues.

* no ``checkpoints/last.pt``: a new run (what a partial run without a checkpoint wrote
  is cleared first, by training itself; nothing else in the folder is touched);
* a checkpoint and no ``end`` record in ``metrics.jsonl``: resumed with ``paidvit
  train --resume`` semantics (the run's own stored config, the same schedule);
* an ``end`` record that was not interrupted: finished, nothing to train.

A run folder whose stored config differs from the requested one is refused (one line
naming the differing key): it belongs to another recipe or budget.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from ..config import Config, config_to_dict, load_config
from ..errors import UserError

logger = logging.getLogger(__name__)


class RunInterrupted(Exception):
    """Training stopped by a signal after writing its checkpoint; re-run to continue."""


def _flatten(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        out.update(_flatten(value, f"{name}.") if isinstance(value, dict) else {name: value})
    return out


def flat_config(cfg: Config) -> dict[str, Any]:
    """The config as ``{dotted key: value}`` (leaves only; lists are values)."""
    return _flatten(config_to_dict(cfg))


def config_difference(a: Config, b: Config, ignore: tuple[str, ...] = ("data.root",)) -> str | None:
    """The first dotted key on which two configs differ, as ``key: a → b``; None if equal."""
    fa, fb = flat_config(a), flat_config(b)
    for key in sorted(set(fa) | set(fb)):
        if key not in ignore and fa.get(key) != fb.get(key):
            return f"{key}: {fa.get(key)!r} → {fb.get(key)!r}"
    return None


def read_metrics(run_dir: str | Path) -> list[dict[str, Any]]:
    """The records of ``RUN_DIR/metrics.jsonl`` (empty when there is none; a torn line is
    skipped)."""
    from ..train.run_dir import read_metrics as read_records

    return read_records(Path(run_dir) / "metrics.jsonl")[0]


def run_state(run_dir: str | Path) -> str:
    """``"new"``, ``"partial"`` (resumable) or ``"finished"``."""
    run_dir = Path(run_dir)
    if not (run_dir / "checkpoints" / "last.pt").is_file():
        return "new"
    ends = [r for r in read_metrics(run_dir) if r.get("event") == "end"]
    return "finished" if ends and not ends[-1].get("interrupted", False) else "partial"


def train_or_resume(cfg: Config, run_dir: str | Path, progress: bool = True) -> str:
    """Bring ``run_dir`` to the end of ``cfg``'s training (progress bar with ``progress``);
    returns what it did.

    Returns ``"trained"``, ``"resumed"`` or ``"reused"``. Raises :class:`UserError`
    when the folder holds a run of another config, and :class:`RunInterrupted` when a
    signal (SIGTERM, SIGUSR1) stopped training after its checkpoint.
    """
    from ..train import train

    run_dir = Path(run_dir)
    state = run_state(run_dir)
    if state != "new":
        stored = load_config(run_dir / "config.yaml")
        diff = config_difference(stored, cfg)
        if diff is not None:
            raise UserError(
                f"{run_dir}: holds a run of another config ({diff}); "
                "choose another --out or pass --fresh"
            )
    if state == "finished":
        logger.info("%s: training already finished, reusing it", run_dir)
        return "reused"
    result = train(cfg, run_dir, resume=state == "partial", progress=progress)
    if result.interrupted:
        raise RunInterrupted(
            f"training stopped by a signal at step {result.progress.step} (checkpoint "
            f"written); run the same command again to continue {run_dir}"
        )
    return "resumed" if state == "partial" else "trained"
