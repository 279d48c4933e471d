"""``paidvit demo`` and ``paidvit lab``: the whole job on synthetic data in one command.

::

    paidvit demo [--out runs/demo] [--device auto] [--steps N] [--fresh] [--set key=value ...]
    paidvit lab  [--out runs/lab] [--budget 2h] [--device auto] [--fresh] [--set key=value ...]

Both generate a synthetic SPEED+ set, train the full PAID-ViT (G3), evaluate it on
validation, lightbox and sunlamp beside chance baselines, write the HTML report and
print the table, the learning curve's start and end and the report's path. Re-running
the same command continues where it stopped (exit status 75 after a SIGTERM or SIGUSR1
stopped it at a checkpoint, as ``paidvit train``). On a CUDA device the GPU recipe runs (full
SO(3), bigger budget). See docs/demo.md for the recipes and the measurements behind them.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..cli_args import MAX_WORKERS, int_in
from ..config_cli import add_set_argument

DEFAULT_WORKERS = min(8, os.cpu_count() or 1)


def _options(args: argparse.Namespace):
    from .budget import parse_duration_s
    from .pipeline import RunOptions

    budget = getattr(args, "budget", None)
    return RunOptions(
        out=Path(args.out),
        device=args.device,
        config=args.config,
        overrides=tuple(args.overrides),
        steps=args.steps,
        budget_s=parse_duration_s(budget) if budget is not None else None,
        workers=args.workers,
        fresh=args.fresh,
        smoke=args.smoke,
        progress=not args.no_progress,
        gradcam=not args.no_gradcam,
    )


def passive_openmp() -> None:
    """Let idle OpenMP threads sleep rather than spin, unless ``OMP_WAIT_POLICY`` is set.

    On a shared or oversubscribed CPU, spinning threads made training steps more than 10×
    slower in our measurements (docs/demo.md). Takes effect only before torch is imported.
    """
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def _run(args: argparse.Namespace) -> int:
    """Run the command; exit status 75 (as ``paidvit train``) when a signal stopped it."""
    passive_openmp()
    from ..train.cli import EXIT_REQUEUE
    from .pipeline import run_demo, run_lab
    from .runs import RunInterrupted
    from .summary import format_result

    options = _options(args)
    try:
        result = (run_demo if args.command == "demo" else run_lab)(options)
    except RunInterrupted as stopped:
        print(f"paidvit {args.command}: {stopped}", file=sys.stderr)
        return EXIT_REQUEUE
    print(format_result(result))
    return 0


def _add_common(parser: argparse.ArgumentParser, out: str) -> None:
    parser.add_argument("--out", default=out, metavar="DIR", help=f"output folder (default {out})")
    parser.add_argument("--device", default="auto", help="auto (GPU recipe on CUDA), cpu, cuda")
    parser.add_argument(
        "--config", default=None, metavar="YAML", help="train this config instead of the recipe's"
    )
    parser.add_argument(
        "--steps",
        type=int_in(1, 10**8),
        default=None,
        metavar="N",
        help="optimizer steps instead of the recipe's",
    )
    parser.add_argument(
        "--workers",
        type=int_in(1, MAX_WORKERS),
        default=DEFAULT_WORKERS,
        metavar="W",
        help=f"dataset generation processes (default {DEFAULT_WORKERS})",
    )
    parser.add_argument(
        "--fresh",
        action="store_true",
        help="train from scratch (the dataset is reused when unchanged)",
    )
    parser.add_argument(
        "--smoke",
        action="store_true",
        help="a seconds-long version on a tiny dataset and model (CI)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--no-gradcam", action="store_true", help="no Grad-CAM in the report")
    add_set_argument(parser)
    parser.set_defaults(func=_run)


def register(subparsers: argparse._SubParsersAction) -> None:
    demo = subparsers.add_parser(
        "demo",
        help="the whole job on synthetic data: generate, train G3, evaluate, report (~10 min CPU)",
        description=__doc__.split("::")[0].strip(),
    )
    _add_common(demo, "runs/demo")
    lab = subparsers.add_parser(
        "lab",
        help="the synthetic lab: full-SO(3) training for a wall-clock budget (resumable)",
        description="Train the full PAID-ViT (G3) on full-SO(3) synthetic data for a "
        "wall-clock budget, checkpointing as it goes; re-run the same command to continue. "
        "See docs/demo.md.",
    )
    _add_common(lab, "runs/lab")
    lab.add_argument(
        "--budget",
        default=None,
        metavar="DURATION",
        help="training time of a new run, e.g. 2h, 90m (default: 2h on CPU, "
        "30m on GPU); a started run keeps its own",
    )
