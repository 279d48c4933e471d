"""A random-init tiny checkpoint and its ONNX export by the command, once per session."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

from tests.inference.checkpoints import write_checkpoint


@pytest.fixture(scope="session")
def export_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny full model (NLL on: three outputs)."""
    return write_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt", seed=1)


@pytest.fixture(scope="session")
def exported(export_ckpt: Path, tmp_path_factory: pytest.TempPathFactory):
    """``(model, onnx_path, stdout)`` of one ``paidvit export`` run on :func:`export_ckpt`."""
    from paidvit.cli import main
    from paidvit.train.checkpoint import load_model_from_checkpoint

    path = tmp_path_factory.mktemp("onnx") / "tiny.onnx"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["export", "--checkpoint", str(export_ckpt), "--out", str(path)])
    assert code == 0, printed.getvalue()
    model, _, _ = load_model_from_checkpoint(export_ckpt)
    return model, path, printed.getvalue()
