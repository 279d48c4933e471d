"""Fixtures of the evaluation tests.

``label_root`` is a SPEED+ root with only ``camera.json`` and the lightbox/sunlamp label
files (no images): enough to write, read and score Kelvins submissions in milliseconds.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from paidvit.eval.predictions import DomainPredictions

from .labels import LABEL_COUNTS, perturbed, random_labels, write_label_root


@pytest.fixture
def label_root(tmp_path: Path) -> Path:
    return write_label_root(tmp_path / "speedplus")


@pytest.fixture
def label_predictions() -> list[DomainPredictions]:
    """Perturbed predictions for every image of :func:`write_label_root`'s default root."""
    return [perturbed(d, *random_labels(n, seed), seed=10 + seed)
            for seed, (d, n) in enumerate(LABEL_COUNTS.items())]  # fmt: skip
