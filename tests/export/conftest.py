"""A random-init tiny checkpoint and its ONNX export, built once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.inference.checkpoints import write_checkpoint


@pytest.fixture(scope="session")
def export_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny full model (NLL on: three outputs)."""
    return write_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt", seed=1)


@pytest.fixture(scope="session")
def exported(export_ckpt: Path, tmp_path_factory: pytest.TempPathFactory):
    """``(model, onnx_path)`` of :func:`export_ckpt`."""
    from paidvit.export import export_onnx
    from paidvit.train.checkpoint import load_model_from_checkpoint

    model, _, _ = load_model_from_checkpoint(export_ckpt)
    path = export_onnx(model, tmp_path_factory.mktemp("onnx") / "tiny.onnx", metadata={"k": 1})
    return model, path
