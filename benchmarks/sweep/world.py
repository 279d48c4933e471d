"""The sweep's world: a small synthetic SPEED+ root and the outputs every command reads.

Built once per sweep folder by running the real commands in subprocesses (so that this
process runs no tensor operation before it forks the cases) and reused while
``WORLD/ready`` exists.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

LOG = logging.getLogger("sweep")
REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "configs" / "tiny.yaml"
FAST = (
    "model.backbone.img_size=32", "train.batch_size=2", "train.epochs=1",
    "train.log_every_steps=1", "train.ckpt_every_steps=2", "eval.batch_size=8",
    "eval.domains=[validation]",
)  # fmt: skip
"""The tiny config made smaller (as the test suite's training tests use it)."""


def fast_sets() -> list[str]:
    return [arg for item in FAST for arg in ("--set", item)]


def _paidvit(*args: str) -> None:
    env = dict(os.environ, OMP_NUM_THREADS="1", HF_HUB_OFFLINE="1")
    cmd = [sys.executable, "-m", "paidvit", *args]
    LOG.info("world: %s", " ".join(args))
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"building the world failed: {' '.join(args)}\n{done.stderr[-2000:]}")


def build_world(world: Path) -> Path:
    """``data/`` (320×200: train 12, validation 6, lightbox 6, sunlamp 6), ``run/`` (one
    epoch of the tiny config), ``eval/`` (its evaluation with the report), ``sub.csv``
    (its submission) and ``cache/`` (a crop cache of the root)."""
    if (world / "ready").exists():
        return world
    world.mkdir(parents=True, exist_ok=True)
    data, run = world / "data", world / "run"
    if not (data / "camera.json").exists():
        _paidvit("synth", str(data), "--train", "12", "--val", "6", "--lightbox", "6",
                 "--sunlamp", "6", "--size", "320x200", "--quiet", "--no-sheet")  # fmt: skip
    if not (run / "checkpoints" / "last.pt").exists():
        _paidvit("train", "--config", str(TINY), "--data", str(data), "--out", str(run),
                 *fast_sets())  # fmt: skip
    if not (world / "eval" / "metrics.json").exists():
        _paidvit("evaluate", "--checkpoint", str(run), "--data", str(data), "--out",
                 str(world / "eval"), "--no-progress", "--no-gradcam")  # fmt: skip
    if not (world / "sub.csv").exists():
        _paidvit("submit", "--checkpoint", str(run), "--data", str(data), "--out",
                 str(world / "sub.csv"), "--no-progress")  # fmt: skip
    if not (world / "cache" / "meta.json").exists():
        _paidvit("data", "cache", str(data), "--out", str(world / "cache"), "--size", "64")
    (world / "ready").write_text("ok\n")
    return world
