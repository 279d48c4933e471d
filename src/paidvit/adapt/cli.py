"""``paidvit adapt --checkpoint CKPT --data ROOT --domain lightbox|sunlamp --out RUN
[--images N] [--steps N] [--boxes-file F] [--set adapt.KEY=VALUE ...]``.

Heavy imports happen inside the command function.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..cli_args import int_in
from ..config_cli import add_set_argument
from ..constants import HIL_DOMAINS

MAX_COUNT = 10**7
"""Upper bound of ``--images`` and ``--steps`` (a count without one could hang the command)."""


def _adapt(args: argparse.Namespace) -> int:
    from .run import AdaptRequest, adapt

    overrides = [f"adapt.domain={args.domain}"]
    overrides += [f"adapt.{k}={v}" for k, v in (("images", args.images), ("steps", args.steps))
                  if v is not None]  # fmt: skip
    if args.boxes_file is not None:
        overrides.append(f"adapt.boxes_file={args.boxes_file}")
    request = AdaptRequest(
        checkpoint=Path(args.checkpoint), data=Path(args.data), out=Path(args.out),
        overrides=[*overrides, *args.overrides], device=args.device,
        progress=not args.no_progress, use_ema=not args.raw_weights,
    )  # fmt: skip
    result = adapt(request)
    record = result.record
    print(f"adapted {record['parameter_count']} parameters on {len(record['images'])} "
          f"{record['domain']} images ({record['box_source']} boxes, {result.step} steps); "
          f"wrote {result.checkpoint}")  # fmt: skip
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "adapt",
        help="refine a model on a domain's unlabelled images (entropy + consistency)",
        description="Label-free refinement on a target domain: updates the normalisation "
        "affines (adapt.params) by minimising the mask head's entropy and the PPC and SE(2) "
        "consistency on the domain's images, never reading its labels. Writes "
        "RUN/checkpoints/last.pt, loadable by evaluate, submit, predict and export; the "
        "same command continues an interrupted run. See docs/adaptation.md.",
    )
    p.add_argument("--checkpoint", required=True, metavar="CKPT", help="the base checkpoint "
                   "file, or a run folder (its checkpoints/last.pt)")  # fmt: skip
    p.add_argument("--data", required=True, metavar="ROOT", help="SPEED+ root")
    p.add_argument("--domain", required=True, choices=HIL_DOMAINS, help="the target domain")
    p.add_argument("--out", required=True, metavar="RUN", help="the adaptation's run folder")
    p.add_argument("--images", type=int_in(1, MAX_COUNT), default=None, metavar="N",
                   help="a seeded random subset of N images (default: all)")  # fmt: skip
    p.add_argument("--steps", type=int_in(1, MAX_COUNT), default=None, metavar="N",
                   help="optimizer steps (default: adapt.steps)")  # fmt: skip
    p.add_argument("--boxes-file", default=None, metavar="CSV",
                   help="crop around these boxes, not the model's own")  # fmt: skip
    p.add_argument("--raw-weights", action="store_true",
                   help="start from the raw weights instead of the EMA weights")  # fmt: skip
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_set_argument(p)
    p.set_defaults(func=_adapt)
