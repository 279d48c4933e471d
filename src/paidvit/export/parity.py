"""onnxruntime sessions and the parity check of an exported graph against PyTorch."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..config_bounds import Interval
from ..errors import UserError
from .onnx_export import INPUT_NAMES, PoseGraph, example_inputs

PARITY_TOLERANCE = 1e-4
TOLERANCE_RANGE = Interval(0.0, math.inf, low_open=True)
"""A parity tolerance: NaN compared as 'never exceeded' and passed every graph."""
"""Largest allowed absolute difference between onnxruntime and PyTorch outputs."""
PARITY_BATCH_SIZES: tuple[int, ...] = (1, 4)
"""Batch sizes of the parity check: 1 and one > 1 (the batch dimension is dynamic)."""


class ParityError(RuntimeError):
    """The exported graph disagrees with PyTorch beyond the tolerance."""


def ort_session(path: str | Path, threads: int | None = None, spinning: bool = False):
    """An onnxruntime CPU session for ``path``.

    Args:
        threads: intra-op threads (None = onnxruntime's default, one per core).
        spinning: let idle intra-op threads busy-wait. Off for fair timing beside
            PyTorch on shared cores (``session.intra_op.allow_spinning = 0``).
    """
    import onnxruntime as ort

    options = ort.SessionOptions()
    if threads is not None:
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    options.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


@dataclass
class ParityReport:
    """Largest ``|onnxruntime − PyTorch|`` per batch size and output name."""

    max_abs: dict[int, dict[str, float]]
    tolerance: float

    @property
    def worst(self) -> float:
        return max(v for per_batch in self.max_abs.values() for v in per_batch.values())

    @property
    def ok(self) -> bool:
        return bool(np.isfinite(self.worst)) and self.worst <= self.tolerance

    def summary(self) -> str:
        parts = [
            f"batch {b}: " + ", ".join(f"{k} {v:.2e}" for k, v in diffs.items())
            for b, diffs in self.max_abs.items()
        ]
        verdict = "ok" if self.ok else "FAILED"
        return f"parity {verdict} (max |ORT − PyTorch| ≤ {self.tolerance:g}?): " + "; ".join(parts)


def check_parity(
    onnx_path: str | Path,
    model: nn.Module,
    *,
    batch_sizes: Sequence[int] = PARITY_BATCH_SIZES,
    tolerance: float = PARITY_TOLERANCE,
    seed: int = 0,
    raise_on_failure: bool = True,
) -> ParityReport:
    """Run the graph with onnxruntime and the model with PyTorch on the same inputs.

    Inputs are :func:`example_inputs` (noise crops, the SPEED+ camera with distortion,
    random crops); every output is compared. Raises :class:`ParityError` when any
    difference exceeds ``tolerance`` (unless ``raise_on_failure`` is False).
    """
    if not TOLERANCE_RANGE.contains(tolerance):
        raise UserError(
            f"parity tolerance must be {TOLERANCE_RANGE.describe(False)}, got {tolerance}"
        )
    graph = PoseGraph(model).eval()
    session = ort_session(onnx_path)
    names = [o.name for o in session.get_outputs()]
    max_abs: dict[int, dict[str, float]] = {}
    for i, batch in enumerate(batch_sizes):
        args = example_inputs(batch, int(model.img_size), seed=seed + i)
        feeds = {name: a.numpy() for name, a in zip(INPUT_NAMES, args, strict=True)}
        got = session.run(None, feeds)
        with torch.no_grad():
            want = graph(*args)
        max_abs[batch] = {
            name: float(np.abs(g - w.numpy()).max())
            for name, g, w in zip(names, got, want, strict=True)
        }
    report = ParityReport(max_abs=max_abs, tolerance=tolerance)
    if raise_on_failure and not report.ok:
        raise ParityError(report.summary())
    return report
