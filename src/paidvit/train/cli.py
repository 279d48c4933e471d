"""``paidvit train``: train on CPU, one GPU, or many through torchrun.

::

    paidvit train --config configs/g3.yaml --data ROOT --out RUN_DIR [--set key=value ...]
    torchrun --nproc_per_node=8 -m paidvit train --config configs/g3.yaml --data ROOT --out RUN_DIR
    paidvit train --resume RUN_DIR              # continue exactly where it stopped

Exit status: 0 when training ended, 2 for a user error (one line on stderr, also when
training diverged), 75 when a signal (SIGTERM, SIGUSR1) stopped it after a checkpoint,
for a scheduler to requeue it with ``--resume``.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path

from ..config_cli import add_set_argument
from ..errors import UserError

EXIT_REQUEUE = 75
"""``EX_TEMPFAIL``: stopped by a signal after writing ``last.pt``; resume later."""

logger = logging.getLogger(__name__)


def _config(args: argparse.Namespace):
    """The config of a new run (file ← --set ← --data), or of the run being resumed."""
    from ..config import load_config

    if args.resume is not None:
        run_dir = Path(args.resume)
        if args.config is not None:
            raise UserError("--resume continues with the run's own config; drop --config")
        if args.out is not None and Path(args.out).resolve() != run_dir.resolve():
            raise UserError("--resume RUN_DIR writes into RUN_DIR; drop --out")
        stored = run_dir / "config.yaml"
        if not stored.is_file():
            raise UserError(f"{run_dir}: not a paidvit run folder (no config.yaml)")
        cfg = load_config(stored, args.overrides)
        if args.overrides:
            logger.warning("resuming with --set overrides: the run is no longer an exact replay")
    else:
        if args.out is None:
            raise UserError("--out RUN_DIR is required (or --resume RUN_DIR)")
        cfg = load_config(args.config, args.overrides)
    cfg.data.skip_bad = cfg.data.skip_bad or args.skip_bad
    if args.data is not None:
        cfg.data.root = str(Path(args.data).expanduser())
    if cfg.data.root is None:
        raise UserError("no dataset: pass --data ROOT (or set data.root)")
    if not Path(cfg.data.root).is_dir():
        raise UserError(f"{cfg.data.root}: dataset root not found (--data)")
    return cfg, Path(args.resume if args.resume is not None else args.out)


def _train(args: argparse.Namespace) -> int:
    from .loop import train

    is_main = int(os.environ.get("RANK", "0")) == 0  # rank 0 speaks for the job
    if not is_main:
        logging.getLogger().setLevel(logging.WARNING)
    cfg, run_dir = _config(args)
    result = train(cfg, run_dir, resume=args.resume is not None)
    if not result.interrupted:
        return 0
    if is_main:
        print(f"paidvit train: stopped by a signal at step {result.progress.step}; continue "
              f"with: paidvit train --resume {run_dir}", file=sys.stderr)  # fmt: skip
    return EXIT_REQUEUE


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train",
        help="train a model (CPU, one GPU, or torchrun DDP)",
        description="Train PAID-ViT into a run folder; `torchrun --nproc_per_node=N -m "
        "paidvit train ...` for several GPUs or nodes. See docs/training.md.",
    )
    parser.add_argument("--config", help="YAML file under configs/ (default: schema defaults)")
    parser.add_argument("--data", metavar="ROOT", help="SPEED+ root (sets data.root)")
    parser.add_argument("--out", metavar="RUN_DIR", help="new run folder (must be empty)")
    parser.add_argument(
        "--resume", metavar="RUN_DIR", help="continue RUN_DIR from checkpoints/last.pt"
    )
    parser.add_argument(
        "--skip-bad",
        action="store_true",
        help="leave out broken dataset entries (listed in RUN_DIR) instead of refusing "
        "(sets data.skip_bad)",
    )
    add_set_argument(parser)
    parser.set_defaults(func=_train)
