"""``paidvit evaluate | submit | score | report | ablate``.

* ``evaluate --checkpoint CKPT --data ROOT [--domains ...] [--boxes SRC] [--boxes-file F]
  --out DIR``: tables with the oracle ``truth`` boxes and the model's own boxes side by
  side, per-image predictions and the HTML report (EMA weights unless ``--raw-weights``).
* ``submit --checkpoint CKPT --data ROOT [--boxes-file F] --out submission.csv`` (or
  ``--predictions DIR/predictions.csv``): the Kelvins submission of the lightbox and
  sunlamp images, made without opening their label files.
* ``score --submission CSV --data ROOT [--out DIR]``: validate a submission strictly and
  print its per-domain table.
* ``report --eval DIR --checkpoint CKPT --data ROOT``: rebuild the HTML report of an
  evaluation from its ``predictions.csv``.
* ``ablate --configs g0.yaml ... --data ROOT [--runs DIR ...] --out DIR``: the cumulative
  ablation table.

Heavy imports (torch, the model, matplotlib) happen inside the command functions.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from ..cli_args import MAX_WORKERS, int_in
from ..config_cli import add_refine_argument, add_set_argument, add_tta_argument
from ..files import check_output_dir, check_output_file

if TYPE_CHECKING:
    from .evaluation import EvalOptions

DEFAULT_HIL = ("lightbox", "sunlamp")
MAX_BATCH = 4096


def _add_model_options(p: argparse.ArgumentParser, required: bool = True) -> None:
    """``--checkpoint``, ``--data`` (both required unless ``required`` is False) and run options."""
    p.add_argument(
        "--checkpoint",
        required=required,
        metavar="CKPT",
        help="checkpoint file, or a run folder (its checkpoints/last.pt)",
    )
    p.add_argument(
        "--data", required=required, metavar="ROOT", help="SPEED+ root (real or synthetic)"
    )
    p.add_argument(
        "--raw-weights", action="store_true", help="use the raw weights instead of the EMA weights"
    )
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N (default: auto)")
    p.add_argument(
        "--batch-size", type=int_in(1, MAX_BATCH), default=None, help="default: eval.batch_size"
    )
    p.add_argument(
        "--workers", type=int_in(0, MAX_WORKERS), default=None, help="default: data.num_workers"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def _options(
    args: argparse.Namespace, domains: list[str] | None = None, report: bool = False,
    boxes: list[str] | None = None,
) -> EvalOptions:  # fmt: skip
    """The evaluation options of a command's arguments."""
    from .evaluation import EvalOptions

    return EvalOptions(
        boxes_file=getattr(args, "boxes_file", None),
        domains=domains,
        use_ema=not args.raw_weights,
        device=args.device,
        batch_size=args.batch_size,
        num_workers=args.workers,
        report=report,
        gradcam=not getattr(args, "no_gradcam", False),
        progress=not args.no_progress,
        boxes=boxes,
        tta=getattr(args, "tta", None),
        refine=getattr(args, "refine", None),
    )


def _add_boxes_options(p: argparse.ArgumentParser, choices: tuple[str, ...], help: str) -> None:
    p.add_argument("--boxes", default=None, choices=choices, help=help)
    p.add_argument(
        "--boxes-file",
        default=None,
        metavar="CSV",
        help="a boxes file: category,filename,x1,y1,x2,y2 per image, no header (the 'file' "
        "source; validated strictly)",
    )
    add_refine_argument(p)


def _print_paths(paths: list[Path]) -> None:
    print("wrote:")
    for path in paths:
        print(f"  {path}")


def _evaluate(args: argparse.Namespace) -> int:
    from .evaluation import evaluate_checkpoint
    from .tables import to_markdown

    check_output_dir(args.out)
    boxes = None if args.boxes is None else [args.boxes]
    options = _options(args, args.domains, report=not args.no_report, boxes=boxes)
    result = evaluate_checkpoint(args.checkpoint, args.data, args.out, options)
    print(to_markdown(result.table), end="")
    _print_paths(result.paths)
    return 0


def _label_free_predictions(args: argparse.Namespace) -> list:
    """The lightbox and sunlamp poses of the checkpoint, from label-free boxes."""
    import logging

    from ..data import open_speedplus
    from ..data.unlabelled import images_folder
    from ..errors import UserError
    from ..inference.tta import check_tta
    from ..train import load_model_from_checkpoint
    from ..train.runtime import resolve_device
    from .boxes import with_refine
    from .evaluation import checkpoint_file
    from .unlabelled import EvalSettings, predict_unlabelled

    root = open_speedplus(args.data)
    domains = [d for d in DEFAULT_HIL if images_folder(root, d).is_dir()]
    if not domains:
        raise UserError(f"{root.root}: no lightbox/images or sunlamp/images folder to submit")
    for missing in sorted(set(DEFAULT_HIL) - set(domains)):
        logging.getLogger(__name__).warning("%s: no images folder, not in the submission", missing)
    device = resolve_device(args.device)
    model, cfg, _ = load_model_from_checkpoint(
        checkpoint_file(args.checkpoint), use_ema=not args.raw_weights, device=device
    )
    cfg = with_refine(cfg, args.refine)
    source = args.boxes or ("file" if args.boxes_file else "mask")
    tta = check_tta(cfg.eval.tta if args.tta is None else args.tta)
    settings = EvalSettings(device, args.batch_size or cfg.eval.batch_size,
                            progress=not args.no_progress, tta=tta)  # fmt: skip
    return predict_unlabelled(model, cfg, root, domains, settings, source, args.boxes_file)


def _submission_rows(path: str, boxes: str | None) -> list:
    """The lightbox/sunlamp predictions of one label-free box source of a predictions.csv."""
    from ..errors import UserError
    from .predictions import read_predictions_csv

    predictions = [p for p in read_predictions_csv(path) if p.domain in DEFAULT_HIL]
    sources = [s for s in dict.fromkeys(p.box_source for p in predictions) if s != "truth"]
    if boxes is None and len(sources) > 1:
        raise UserError(f"{path}: rows of the box sources {sources}; choose one with --boxes")
    chosen = boxes or (sources[0] if sources else None)
    if chosen is None:
        raise UserError(
            f"{path}: every lightbox/sunlamp row was cropped around oracle (truth) boxes from "
            "the test labels, which a submission must not use; evaluate with the model's own "
            "boxes (--boxes mask, or --boxes-file), or submit --checkpoint CKPT --data ROOT"
        )
    return [p for p in predictions if p.box_source == chosen]


def _submit(args: argparse.Namespace) -> int:
    from ..errors import UserError
    from .kelvins import write_submission

    check_output_file(args.out)  # before the evaluation, not after
    if args.predictions:
        predictions = _submission_rows(args.predictions, args.boxes)
    elif args.checkpoint and args.data:
        predictions = _label_free_predictions(args)
    else:
        raise UserError("submit needs --checkpoint and --data, or --predictions")
    path = write_submission(args.out, predictions)
    counts = ", ".join(f"{p.domain} {len(p)}" for p in predictions if p.domain in DEFAULT_HIL)
    print(f"{counts} images ({predictions[0].box_source} boxes; no label file read)")
    _print_paths([path])
    return 0


def _score(args: argparse.Namespace) -> int:
    from ..data import open_speedplus
    from .kelvins import read_submission
    from .tables import results_table, to_markdown, write_tables

    if args.out:
        check_output_dir(args.out)
    predictions = read_submission(args.submission, open_speedplus(args.data))
    table = results_table(
        predictions,
        {
            "submission": str(Path(args.submission).resolve()),
            "data": str(Path(args.data).resolve()),
        },
    )
    print(to_markdown(table), end="")
    if args.out:
        _print_paths(write_tables(table, args.out, stem="score"))
    return 0


def _report(args: argparse.Namespace) -> int:
    from ..data import open_speedplus
    from ..errors import UserError
    from ..train import load_model_from_checkpoint
    from ..train.runtime import resolve_device
    from .evaluation import checkpoint_file, write_report
    from .predictions import read_predictions_csv
    from .tables import read_table

    eval_dir = Path(args.eval)
    check_output_dir(args.out or eval_dir / "report")
    table = read_table(eval_dir / "metrics.json")
    predictions = read_predictions_csv(eval_dir / "predictions.csv")
    checkpoint = args.checkpoint or table.get("meta", {}).get("checkpoint")
    if not checkpoint:
        raise UserError(f"{eval_dir}/metrics.json: no checkpoint recorded; pass --checkpoint")
    data = args.data or table.get("meta", {}).get("data")
    if not data:
        raise UserError(f"{eval_dir}/metrics.json: no data root recorded; pass --data")
    options = _options(args, report=True)
    model, cfg, _ = load_model_from_checkpoint(
        checkpoint_file(checkpoint), use_ema=options.use_ema, device=resolve_device(args.device)
    )
    out = Path(args.out) if args.out else eval_dir / "report"
    path = write_report(model, cfg, open_speedplus(data), table, predictions, out, options)
    _print_paths([path, path.parent / "figures"])
    return 0


def _ablate(args: argparse.Namespace) -> int:
    from .ablation import AblationOptions, run_ablation

    check_output_dir(args.out)
    options = AblationOptions(
        configs=args.configs,
        runs=args.runs,
        overrides=args.overrides,
        domains=args.domains,
        checkpoint_name=args.checkpoint_name,
        eval=_options(args, args.domains, report=args.report, boxes=[args.boxes]),
    )
    result = run_ablation(args.data, args.out, options)
    print(result.markdown, end="")
    _print_paths(result.paths)
    return 0


def _register_evaluate(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("evaluate", help="per-domain tables, predictions and HTML report")
    _add_model_options(p)
    add_tta_argument(p)
    p.add_argument(
        "--domains",
        nargs="+",
        default=None,
        metavar="DOMAIN",
        help="validation, lightbox, sunlamp (default: those of eval.domains that exist)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    _add_boxes_options(
        p,
        ("truth", "mask", "file"),
        "evaluate one box source only: truth (oracle boxes from the labels), mask (the "
        "model's own two-pass localisation) or file (--boxes-file); default: truth and the "
        "model's own (mask, or file with --boxes-file) side by side",
    )
    p.add_argument("--no-report", action="store_true", help="skip the HTML report")
    p.add_argument("--no-gradcam", action="store_true", help="report without Grad-CAM maps")
    p.set_defaults(func=_evaluate)


def _register_submit_score(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "submit", help="write a Kelvins submission CSV (never reads the test labels)"
    )
    p.add_argument("--predictions", metavar="CSV", help="an evaluation's predictions.csv")
    _add_model_options(p, required=False)
    add_tta_argument(p)
    _add_boxes_options(
        p,
        ("mask", "file"),
        "where the crops' boxes come from: mask (the model's two-pass localisation; the "
        "default) or file (--boxes-file, the default when given); with --predictions, which "
        "rows to take",
    )
    p.add_argument("--out", required=True, metavar="CSV", help="the submission file to write")
    p.set_defaults(func=_submit)
    p = subparsers.add_parser("score", help="validate and score a Kelvins submission")
    p.add_argument("--submission", required=True, metavar="CSV")
    p.add_argument("--data", required=True, metavar="ROOT", help="SPEED+ root with HIL labels")
    p.add_argument("--out", metavar="DIR", help="also write score.json and score.md here")
    p.set_defaults(func=_score)


def _register_report_ablate(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("report", help="rebuild an evaluation's HTML report")
    p.add_argument("--eval", required=True, metavar="DIR", help="folder written by evaluate")
    _add_model_options(p, required=False)
    p.add_argument("--out", metavar="DIR", help="default: DIR/report")
    p.add_argument("--no-gradcam", action="store_true", help="report without Grad-CAM maps")
    p.set_defaults(func=_report)
    p = subparsers.add_parser("ablate", help="train/evaluate variants, cumulative ablation table")
    p.add_argument(
        "--configs",
        nargs="+",
        required=True,
        metavar="YAML",
        help="the stages in order, e.g. configs/g0.yaml ... configs/g3.yaml",
    )
    p.add_argument(
        "--runs",
        nargs="+",
        default=None,
        metavar="DIR",
        help="finished run folders, one per config (skip training)",
    )
    p.add_argument("--data", required=True, metavar="ROOT")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--domains", nargs="+", default=list(DEFAULT_HIL), metavar="DOMAIN")
    p.add_argument(
        "--checkpoint-name",
        default="last",
        choices=("last", "best"),
        help="which checkpoint of each run to evaluate (default: last)",
    )
    p.add_argument("--report", action="store_true", help="also write each stage's HTML report")
    p.add_argument(
        "--boxes",
        default="truth",
        choices=("truth", "mask", "file"),
        help="the box source of every stage (default truth: oracle boxes from the labels, the "
        "only one G0 without a mask head can use; the table states it)",
    )
    p.add_argument("--boxes-file", default=None, metavar="CSV", help="boxes for --boxes file")
    p.add_argument("--raw-weights", action="store_true", help="evaluate the raw weights")
    p.add_argument("--device", default="auto")
    p.add_argument("--batch-size", type=int_in(1, MAX_BATCH), default=None)
    p.add_argument("--workers", type=int_in(0, MAX_WORKERS), default=None)
    p.add_argument("--no-progress", action="store_true")
    add_set_argument(p)
    p.set_defaults(func=_ablate)


def register(subparsers: argparse._SubParsersAction) -> None:
    _register_evaluate(subparsers)
    _register_submit_score(subparsers)
    _register_report_ablate(subparsers)
