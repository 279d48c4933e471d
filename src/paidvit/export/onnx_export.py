"""One ONNX graph from crop to camera-frame pose, with the recovery inside.

Graph interface (batch dimension ``batch`` dynamic, float32):

=================  =============  ================================================
name               shape          meaning
=================  =============  ================================================
``crop_image``     (B, 3, S, S)   crop, three grey channels normalised (mean/std)
``crop``           (B, 3)         ``(crop_cx, crop_cy, s)`` full-image pixels
``K``              (B, 3, 3)      intrinsics, pixels
``dist``           (B, 5)         OpenCV ``(k1, k2, p1, p2, k3)``
``R_cam_obj``      (B, 3, 3)      output: ``x_cam = R x_obj + t``
``t_cam_obj``      (B, 3)         output: metres
``pose_logvar``    (B, 9)         output, only with ``model.nll``: log σ² of the 9 outputs
=================  =============  ================================================

The recovery is the model's own :func:`paidvit.models.output_to_pose` (the one function
of the loss and evaluation): Gram–Schmidt for the rotation (no SVD) and the fixed-point
undistortion unrolled into plain arithmetic (no Loop node). The exporter is PyTorch's
TorchScript-based ``torch.onnx.export(dynamo=False)`` by default: with torch 2.14 it
needs nothing beyond ``onnx`` and exports the tiny model in ~2 s; the ``dynamo``
exporter also works but needs the ``onnxscript`` package and is ~10× slower to export.
The input size, normalisation and recovery settings are stored as ONNX metadata.
"""

from __future__ import annotations

import json
import logging
import warnings
from pathlib import Path
from typing import Literal

import torch
from torch import Tensor, nn

from ..errors import UserError
from ..files import check_output_file, write_bytes

logger = logging.getLogger(__name__)

INPUT_NAMES: tuple[str, ...] = ("crop_image", "crop", "K", "dist")
POSE_OUTPUT_NAMES: tuple[str, ...] = ("R_cam_obj", "t_cam_obj")
LOGVAR_OUTPUT_NAME = "pose_logvar"
MIN_OPSET = 17
DEFAULT_OPSET = 17
Exporter = Literal["torchscript", "dynamo"]
MAX_OPSET: dict[str, int] = {"torchscript": 20, "dynamo": 23}
"""The newest opset each torch 2.x exporter writes (torch.onnx's own limits)."""


class PoseGraph(nn.Module):
    """``(crop_image, crop, K, dist) → (R_cam_obj, t_cam_obj[, pose_logvar])``.

    Wraps a :class:`~paidvit.models.PaidViT` (or any module with its interface:
    ``forward(image, with_mask=, with_aux=)`` returning ``.pose`` / ``.pose_logvar`` and
    ``recover(pose, K, dist, crop)``) in eval mode.
    """

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model.eval()

    @property
    def output_names(self) -> tuple[str, ...]:
        nll = bool(getattr(getattr(self.model, "pose_head", None), "nll", False))
        return (*POSE_OUTPUT_NAMES, LOGVAR_OUTPUT_NAME) if nll else POSE_OUTPUT_NAMES

    def forward(self, crop_image: Tensor, crop: Tensor, K: Tensor, dist: Tensor):
        out = self.model(crop_image, with_mask=False, with_aux=False)
        R_cam_obj, t_cam_obj = self.model.recover(out.pose, K, dist, crop)  # (B, 3, 3), (B, 3)
        if out.pose_logvar is None:
            return R_cam_obj, t_cam_obj
        return R_cam_obj, t_cam_obj, out.pose_logvar


def example_inputs(
    batch: int, img_size: int, seed: int = 0, dtype: torch.dtype = torch.float32
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Plausible random graph inputs: noise crops, SPEED+ camera, crops inside the image.

    Crops are centred uniformly in the 1920×1200 image with sides 150–1200 px; the
    returned tuple follows :data:`INPUT_NAMES`.
    """
    from ..inference.predictor import default_camera

    g = torch.Generator().manual_seed(seed)
    cam = default_camera()
    image = torch.randn(batch, 3, img_size, img_size, generator=g, dtype=dtype)
    w, h = cam.image_size
    uv = torch.rand(batch, 2, generator=g, dtype=torch.float64) * torch.tensor([w, h]) - 0.5
    side = 150 + 1050 * torch.rand(batch, 1, generator=g, dtype=torch.float64)
    crop = torch.cat((uv, side), dim=-1).to(dtype)
    K = cam.K.to(dtype).expand(batch, 3, 3).contiguous()
    dist = cam.dist.to(dtype).expand(batch, 5).contiguous()
    return image, crop, K, dist


def _export(graph: PoseGraph, args: tuple[Tensor, ...], opset: int, exporter: str):
    """The exported graph as an ``onnx.ModelProto`` (in memory: the file is written once,
    atomically, by :func:`export_onnx`)."""
    import io

    import onnx

    names = graph.output_names
    common = dict(input_names=list(INPUT_NAMES), output_names=list(names), opset_version=opset)
    if exporter == "torchscript":
        axes = {name: {0: "batch"} for name in (*INPUT_NAMES, *names)}
        buffer = io.BytesIO()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # legacy-exporter deprecation and tracer notes
            torch.onnx.export(graph, args, buffer, dynamic_axes=axes, dynamo=False, **common)
        return onnx.load_model_from_string(buffer.getvalue())
    try:
        import onnxscript  # noqa: F401
    except ImportError:
        raise UserError(
            "--exporter dynamo needs the onnxscript package (pip install onnxscript); "
            "the default torchscript exporter does not"
        ) from None
    batch = torch.export.Dim("batch", min=1, max=4096)
    shapes = tuple({0: batch} for _ in INPUT_NAMES)
    program = torch.onnx.export(graph, args, dynamo=True, dynamic_shapes=shapes, **common)
    return program.model_proto


def check_export_target(path: str | Path, opset: int, exporter: Exporter = "torchscript") -> Path:
    """Raise :class:`UserError` unless ``path`` ends in ``.onnx``, its folder exists and is
    writable, ``path`` is not a folder, and ``opset`` is in 17..:data:`MAX_OPSET` of the
    exporter."""
    if not MIN_OPSET <= opset <= MAX_OPSET[exporter]:
        raise UserError(f"--opset must be in {MIN_OPSET}..{MAX_OPSET[exporter]} for the "
                        f"{exporter} exporter, got {opset}")  # fmt: skip
    path = Path(path)
    if path.suffix.lower() != ".onnx":
        raise UserError(f"{path}: an ONNX file must end in .onnx")
    if not path.parent.is_dir():
        raise UserError(f"{path.parent}: output folder not found")
    return check_output_file(path)


def export_onnx(
    model: nn.Module,
    path: str | Path,
    *,
    opset: int = DEFAULT_OPSET,
    exporter: Exporter = "torchscript",
    metadata: dict[str, object] | None = None,
) -> Path:
    """Export ``model`` as the crop → pose graph of this module to ``path``.

    Args:
        model: the model (its ``img_size`` gives the input side).
        opset: ONNX opset (≥ 17).
        exporter: ``"torchscript"`` (default) or ``"dynamo"`` (needs onnxscript).
        metadata: extra key → JSON-serialisable value stored in the model's metadata.
    Returns:
        the written path.
    """
    import onnx

    path = check_export_target(path, opset, exporter)
    graph = PoseGraph(model).eval()
    args = example_inputs(2, int(model.img_size))
    with torch.no_grad():
        proto = _export(graph, args, opset, exporter)
    for key, value in (metadata or {}).items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, json.dumps(value)
    onnx.checker.check_model(proto)
    write_bytes(path, proto.SerializeToString())
    written = graph_opset(proto)
    if written != opset:  # the dynamo exporter falls back to its own opset (18) when asked 17
        logger.warning("%s: the %s exporter wrote opset %d, not %d", path, exporter, written, opset)
    logger.info("exported %s (opset %d, %s exporter)", path, written, exporter)
    return path


def graph_opset(model: str | Path | object) -> int:
    """The default-domain opset of an ONNX model (a path or a loaded ``ModelProto``)."""
    import onnx

    proto = onnx.load(str(model)) if isinstance(model, str | Path) else model
    return next(o.version for o in proto.opset_import if o.domain in ("", "ai.onnx"))
