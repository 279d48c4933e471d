"""``paidvit predict IMAGE_OR_FOLDER... --checkpoint CKPT [--camera camera.json]
[--bbox x1,y1,x2,y2] --out DIR``.

Writes, per image, ``DIR/<stem>.json`` (the :class:`~paidvit.inference.PoseResult`
fields plus the image path and checkpoint) and ``DIR/<stem>_overlay.png``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..cli_args import number_in
from ..config_cli import add_refine_argument, add_tta_argument
from ..errors import UserError
from ..files import check_output_dir, ensure_dir, write_image, write_json


def parse_bbox(text: str) -> tuple[float, float, float, float]:
    """``"x1,y1,x2,y2"`` → 4 floats; :class:`UserError` otherwise."""
    from ..eval.csv_text import parse_number  # the strict grammar: no 1_0, no ١٢

    parts = text.split(",")
    try:
        values = tuple(parse_number(p.strip()) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 4:
        raise UserError(f"--bbox expects x1,y1,x2,y2 (4 numbers), got {text!r}")
    return values  # type: ignore[return-value]


def _output_stems(images: list[Path]) -> list[str]:
    stems = [p.stem for p in images]
    seen: set[str] = set()
    for image, stem in zip(images, stems, strict=True):
        if stem in seen:
            raise UserError(
                f"{image}: another input has the same name {stem!r}; "
                "predict them into separate --out folders"
            )
        seen.add(stem)
    return stems


def _predict(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..data.speedplus import read_camera
    from ..train.runtime import resolve_device
    from .images import list_images, read_image
    from .overlay import draw_pose_overlay
    from .predictor import Predictor, resolve_camera

    images = list_images(args.inputs)
    stems = _output_stems(images)
    bbox = parse_bbox(args.bbox) if args.bbox is not None else None
    camera = read_camera(args.camera) if args.camera is not None else None
    out = ensure_dir(check_output_dir(args.out))
    device = resolve_device(args.device)
    predictor = Predictor.from_checkpoint(
        args.checkpoint, device, use_ema=not args.raw_weights, tta=args.tta
    )
    if args.mask_threshold is not None:
        predictor.mask_threshold = args.mask_threshold
    if args.refine is not None:
        predictor.refine = args.refine
    for image, stem in tqdm(
        list(zip(images, stems, strict=True)), desc="predict", unit="img", disable=len(images) < 2
    ):
        start = time.perf_counter()
        gray = read_image(image)
        decode_ms = 1e3 * (time.perf_counter() - start)
        result = predictor.predict(gray, camera, bbox, name=str(image))
        timings = result.timings_ms
        timings["total"] += decode_ms - timings["decode"]
        timings["decode"] = decode_ms  # file decoding, not only the array conversion
        record = {"image": str(image), "checkpoint": str(args.checkpoint), **result.to_dict()}
        write_json(out / f"{stem}.json", record, indent=2)
        if not args.no_overlay:
            cam = resolve_camera(camera, result.image_size, str(image))
            picture = draw_pose_overlay(
                gray, result.R_cam_obj, result.t_cam_obj, cam.K, cam.dist, result.box
            )
            write_image(out / f"{stem}_overlay.png", picture)
        if len(images) == 1:
            q, t = result.q_wxyz, result.t_cam_obj
            print(
                f"{image}: q_wxyz {q.round(5).tolist()} t_cam_obj_m {t.round(4).tolist()} "
                f"(box from {result.box_source})"
            )
    print(f"wrote {len(images)} prediction(s) to {out}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "predict",
        help="pose from raw images (finds the target with the mask head unless --bbox)",
        description="Predict the camera-frame pose of the target in each image: one JSON "
        "(quaternion wxyz, translation in m, σ with NLL, box, timings) and one overlay PNG "
        "per image.",
    )
    parser.add_argument(
        "inputs",
        nargs="+",
        metavar="IMAGE_OR_FOLDER",
        help="image files (8/16-bit, grey/RGB) or folders of them",
    )
    parser.add_argument("--checkpoint", required=True, help="training checkpoint or run folder")
    parser.add_argument("--camera", help="camera.json of the images (default: the SPEED+ camera)")
    parser.add_argument(
        "--bbox",
        metavar="x1,y1,x2,y2",
        help="target box in full-image pixels (skips the localisation pass); "
        "write --bbox=-0.5,... when x1 is negative",
    )
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument(
        "--device", default="auto", help="torch device (default: auto = cuda if present, else cpu)"
    )
    parser.add_argument(
        "--raw-weights", action="store_true", help="use the raw weights instead of the EMA weights"
    )
    parser.add_argument(
        "--mask-threshold",
        type=number_in("paidvit.inference.localization:THRESHOLD_RANGE"),
        default=None,
        help="mask probability threshold of the localisation pass, in (0, 1) (0.5)",
    )
    parser.add_argument("--no-overlay", action="store_true", help="skip the overlay PNGs")
    add_tta_argument(parser)
    add_refine_argument(parser)
    parser.set_defaults(func=_predict)
