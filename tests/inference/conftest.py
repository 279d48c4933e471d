"""Session-scoped random-init checkpoints for the inference tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from .checkpoints import write_checkpoint


@pytest.fixture(scope="session")
def tiny_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Full model (mask head, NLL) whose mask head marks the whole crop as target."""
    return write_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt", mask_logit_bias=20.0)


@pytest.fixture(scope="session")
def g0_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """G0: no mask head, no NLL."""
    return write_checkpoint(tmp_path_factory.mktemp("ckpt") / "g0.pt", config="g0.yaml")
