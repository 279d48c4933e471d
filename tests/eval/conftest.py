"""Fixtures of the evaluation tests.

``label_root`` is a SPEED+ root with only ``camera.json`` and the lightbox/sunlamp label
files (no images): enough to write, read and score Kelvins submissions in milliseconds.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from paidvit.eval.predictions import DomainPredictions

from .labels import (
    LABEL_COUNTS,
    perturbed,
    random_labels,
    write_label_root,
    write_random_checkpoint,
)


@pytest.fixture
def label_root(tmp_path: Path) -> Path:
    return write_label_root(tmp_path / "speedplus")


@pytest.fixture
def label_predictions() -> list[DomainPredictions]:
    """Perturbed predictions for every image of :func:`write_label_root`'s default root."""
    return [
        perturbed(d, *random_labels(n, seed), seed=10 + seed)
        for seed, (d, n) in enumerate(LABEL_COUNTS.items())
    ]


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A random-init tiny G3 checkpoint (EMA weights differ from the raw ones)."""
    return write_random_checkpoint(
        tmp_path_factory.mktemp("ckpt") / "last.pt", "configs/g3.yaml", seed=0
    )


@pytest.fixture(scope="session")
def evaluation(speedplus_mini: Path, tiny_checkpoint: Path, tmp_path_factory) -> Path:
    """``paidvit evaluate`` of the tiny checkpoint on every domain of the mini set, with report."""
    from paidvit.cli import main

    out = tmp_path_factory.mktemp("evaluation")
    argv = ["evaluate", "--checkpoint", str(tiny_checkpoint), "--data", str(speedplus_mini),
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    return out
