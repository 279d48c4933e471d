"""Helpers for the training tests: the tiny config made smaller, and the CLI in a subprocess.

Subprocesses run with one intra-op thread (``OMP_NUM_THREADS=1``): on the shared CPU
machine several threads per process spin against each other and run 5–10× slower.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest
import timm  # noqa: F401 (see below)
import torch

# timm imports torchvision → torch._dynamo → triton. Importing triton *after* an EGL
# context exists in the process (the speedplus_mini fixture renders with Mesa llvmpipe)
# segfaults (two LLVMs); before it, both work. So timm is loaded at collection time.

TINY_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "tiny.yaml"

FAST_OVERRIDES: tuple[str, ...] = (
    "model.backbone.img_size=32",
    "train.batch_size=2",
    "train.epochs=2",
    "train.log_every_steps=1",
    "train.ckpt_every_steps=2",
    "eval.batch_size=8",
    "eval.domains=[validation]",
)
"""The tiny config at 32×32 input, 2 images a batch: speedplus_mini's 12 training images
make 6 batches per epoch on one process."""


def set_args(overrides: Sequence[str]) -> list[str]:
    return [arg for item in overrides for arg in ("--set", item)]


def train_args(root: Path, out: Path, *extra: str) -> list[str]:
    """``train --config tiny --data ROOT --out OUT --set ...`` with :data:`FAST_OVERRIDES`."""
    return [
        "train", "--config", str(TINY_CONFIG), "--data", str(root), "--out", str(out),
        *set_args(FAST_OVERRIDES), *extra,
    ]  # fmt: skip


def subprocess_env() -> dict[str, str]:
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env.pop("RANK", None)
    env.pop("WORLD_SIZE", None)
    return env


def run_paidvit(args: Sequence[str], timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m paidvit ARGS`` in a subprocess (text output captured)."""
    return subprocess.run(
        [sys.executable, "-m", "paidvit", *args],
        capture_output=True, text=True, env=subprocess_env(), timeout=timeout, check=False,
    )  # fmt: skip


DETERMINISTIC: tuple[str, ...] = ("--set", "train.deterministic=true")
REFERENCE_STEPS = 12
"""Updates of the reference run: 2 epochs × 6 batches."""


@contextlib.contextmanager
def one_thread_and_restored_globals() -> Iterator[None]:
    """One torch thread in-process; the determinism flag restored afterwards."""
    threads, deterministic = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(deterministic)


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    with one_thread_and_restored_globals():
        yield


@pytest.fixture(scope="session")
def reference_run(speedplus_mini: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted deterministic run of :data:`FAST_OVERRIDES` (in-process), read-only."""
    from paidvit.cli import main

    run = tmp_path_factory.mktemp("reference") / "run"
    with one_thread_and_restored_globals():
        assert main(train_args(speedplus_mini, run, *DETERMINISTIC)) == 0
    return run
