"""ONNX export of the crop → camera-frame pose graph, and its onnxruntime parity check.

* :func:`export_onnx` — :class:`PoseGraph` (model + recovery) to an ONNX file with a
  dynamic batch; inputs :data:`INPUT_NAMES`, outputs ``R_cam_obj``, ``t_cam_obj``
  (+ ``pose_logvar`` with NLL).
* :func:`check_parity` — onnxruntime vs PyTorch on the same inputs (batch 1 and 4),
  :class:`ParityError` beyond :data:`PARITY_TOLERANCE`; :func:`ort_session`.

Names are imported lazily, so ``paidvit --help`` does not pay for torch.
"""

# ruff: noqa: F401  (the TYPE_CHECKING imports are the static view of __all__)
from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "DEFAULT_OPSET": "onnx_export",
    "INPUT_NAMES": "onnx_export",
    "PoseGraph": "onnx_export",
    "example_inputs": "onnx_export",
    "export_onnx": "onnx_export",
    "PARITY_BATCH_SIZES": "parity",
    "PARITY_TOLERANCE": "parity",
    "ParityError": "parity",
    "ParityReport": "parity",
    "check_parity": "parity",
    "ort_session": "parity",
}
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # static names for IDEs and type checkers
    from .onnx_export import DEFAULT_OPSET, INPUT_NAMES, PoseGraph, example_inputs, export_onnx
    from .parity import (
        PARITY_BATCH_SIZES,
        PARITY_TOLERANCE,
        ParityError,
        ParityReport,
        check_parity,
        ort_session,
    )


__getattr__ = lazy_exports(__name__, _EXPORTS)
