"""``paidvit export --checkpoint CKPT --out model.onnx``: export, then check parity.

The command exports the crop → pose graph (:mod:`paidvit.export.onnx_export`), then runs
it with onnxruntime beside PyTorch at batch 1 and 4 and fails (exit status 1) when any
output differs by more than the tolerance; the file is kept for inspection.
"""

from __future__ import annotations

import argparse
import sys

from ..cli_args import number_in


def _export(args: argparse.Namespace) -> int:
    from .. import __version__
    from ..inference.images import InputSpec
    from ..train.checkpoint import load_model_from_checkpoint
    from .onnx_export import DEFAULT_OPSET, check_export_target, export_onnx, graph_opset
    from .parity import PARITY_TOLERANCE, ParityError, check_parity

    opset = DEFAULT_OPSET if args.opset is None else args.opset
    tolerance = PARITY_TOLERANCE if args.tolerance is None else args.tolerance
    check_export_target(args.out, opset, args.exporter)  # before the (slow) checkpoint load
    model, cfg, extra = load_model_from_checkpoint(args.checkpoint, use_ema=not args.raw_weights)
    spec = InputSpec.from_model_config(cfg.model)
    metadata = {
        "paidvit_version": __version__,
        "checkpoint": str(args.checkpoint),
        "weights": extra["weights"],
        "img_size": spec.img_size,
        "mean": list(spec.mean),
        "std": list(spec.std),
        "pad": cfg.data.pad,
        "rotation_target": cfg.model.rotation_target,
        "depth_ref_m": cfg.model.depth_ref_m,
        "input_channels": "three identical grey channels, (x - mean) / std, x in [0, 1]",
    }
    path = export_onnx(model, args.out, opset=opset, exporter=args.exporter, metadata=metadata)
    written = graph_opset(path)
    print(f"wrote {path} (opset {written}, {args.exporter} exporter, input {spec.img_size}px)")
    try:
        report = check_parity(path, model, tolerance=tolerance)
    except ParityError as exc:
        print(f"paidvit export: error: {exc}; {path} kept for inspection", file=sys.stderr)
        return 1
    print(report.summary())
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "export",
        help="export crop → camera-frame pose as one ONNX graph (with a parity check)",
        description="Export crop_image, crop, K, dist → R_cam_obj, t_cam_obj (+ pose_logvar) "
        "with the geometric recovery inside the graph and a dynamic batch; then check it "
        "against PyTorch with onnxruntime (batch 1 and 4).",
    )
    parser.add_argument("--checkpoint", required=True, help="training checkpoint or run folder")
    parser.add_argument("--out", required=True, help="the .onnx file to write")
    parser.add_argument("--opset", type=int, default=None, help="ONNX opset, ≥ 17 (default 17)")
    parser.add_argument(
        "--exporter",
        choices=("torchscript", "dynamo"),
        default="torchscript",
        help="torch.onnx exporter (dynamo needs onnxscript)",
    )
    parser.add_argument(
        "--tolerance",
        type=number_in("paidvit.export.parity:TOLERANCE_RANGE"),
        default=None,
        help="largest allowed |onnxruntime - PyTorch|, > 0 (default 1e-4)",
    )
    parser.add_argument(
        "--raw-weights", action="store_true", help="use the raw weights instead of the EMA weights"
    )
    parser.set_defaults(func=_export)
