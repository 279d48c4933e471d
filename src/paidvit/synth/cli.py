"""``paidvit synth OUT ...`` (generate a dataset) and ``paidvit synth sheet ROOT`` (draw one).

::

    paidvit synth OUT [--train N] [--val N] [--lightbox N] [--sunlamp N] [--size WxH]
                      [--seed S] [--workers W] [--corridor] [--overwrite] [--no-sheet]
    paidvit synth sheet ROOT [--out PNG] [--n N] [--width PX]

The first form writes a SPEED+-layout dataset to OUT, prints a summary (counts, time,
images/s, per domain the mean intensity, saturated and shadowed-foreground fractions,
target/background contrast and visible/seen keypoints per image) and draws
``OUT/contact_sheet.png``. The second draws the contact sheet of any SPEED+-layout
root, real or synthetic. (To generate into a folder literally named ``sheet``, write
``./sheet``.)
"""

from __future__ import annotations

import argparse
import re

from ..cli_args import MAX_SEED, MAX_WORKERS
from ..errors import UserError

DEFAULT_COUNTS = {"train": 240, "val": 60, "lightbox": 60, "sunlamp": 60}
DEFAULT_SIZE = "640x400"
DEFAULT_WORKERS = 1
MAX_IMAGES = 1_000_000
"""Images per split one command renders (SPEED+ has 60,000 in all)."""
SHEET_SAMPLES = 4
SHEET_WIDTH_PX = 320
USAGE = (
    "paidvit synth OUT [options]\n       paidvit synth sheet ROOT [--out PNG] [--n N] [--width PX]"
)
DESCRIPTION = (
    "Generate a synthetic SPEED+-layout dataset in OUT (three illumination domains, masks, "
    "camera.json), print a summary and draw OUT/contact_sheet.png; or draw the contact "
    "sheet of any SPEED+-layout ROOT. Use ./sheet for an output folder named 'sheet'."
)


def parse_size(text: str) -> tuple[int, int]:
    """``"640x400"`` → ``(640, 400)``; UserError on anything else."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise UserError(f"--size must look like WIDTHxHEIGHT, e.g. 640x400, got {text!r}")
    return int(match[1]), int(match[2])


def parse_count(option: str, text: str, high: int = MAX_IMAGES) -> int:
    """An integer option value in ``0..high``; UserError naming the option otherwise."""
    if not re.fullmatch(r"\s*-?\d{1,20}\s*", text) or int(text) < 0:
        raise UserError(f"{option} must be a non-negative integer, got {text!r}")
    if int(text) > high:
        raise UserError(f"{option} must be at most {high}, got {int(text)}")
    return int(text)


def _generate(args: argparse.Namespace) -> int:
    from .dataset import generate_dataset
    from .poses import CorridorPoseSampler, UniformPoseSampler
    from .sheet import draw_contact_sheet

    if args.root is not None:
        raise UserError(f"unexpected argument {args.root!r} (did you mean `synth sheet ROOT`?)")
    counts = {k: parse_count(f"--{k}", getattr(args, k)) for k in DEFAULT_COUNTS}
    workers = parse_count("--workers", args.workers, MAX_WORKERS)
    if workers < 1:
        raise UserError("--workers must be at least 1")
    summary = generate_dataset(
        args.target,
        n_train=counts["train"],
        n_val=counts["val"],
        n_lightbox=counts["lightbox"],
        n_sunlamp=counts["sunlamp"],
        size=parse_size(args.size),
        seed=parse_count("--seed", args.seed, MAX_SEED),
        workers=workers,
        progress=not args.quiet,
        pose_sampler=CorridorPoseSampler() if args.corridor else UniformPoseSampler(),
        overwrite=args.overwrite,
    )
    print(summary.format())
    if not args.no_sheet:
        print(f"contact sheet: {draw_contact_sheet(summary.root, n_per_domain=SHEET_SAMPLES)}")
    return 0


def _sheet(args: argparse.Namespace) -> int:
    from .sheet import draw_contact_sheet

    if args.root is None:
        raise UserError("`synth sheet` needs the dataset ROOT to draw")
    n, width = parse_count("--n", args.n, 64), parse_count("--width", args.width, 4096)
    if width < 16:
        raise UserError(f"--width must be at least 16 pixels, got {width}")
    print(draw_contact_sheet(args.root, args.out, n_per_domain=n, width=width))
    return 0


def _dispatch(args: argparse.Namespace) -> int:
    return _sheet(args) if args.target == "sheet" else _generate(args)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "synth",
        help="generate a synthetic SPEED+-format dataset (or draw a contact sheet)",
        usage=USAGE,
        description=DESCRIPTION,
    )
    parser.add_argument("target", metavar="OUT", help="new dataset folder, or `sheet`")
    parser.add_argument("root", nargs="?", metavar="ROOT", help="with `sheet`: the dataset root")
    gen = parser.add_argument_group("generation")
    for name, default in DEFAULT_COUNTS.items():
        gen.add_argument(
            f"--{name}",
            default=str(default),
            metavar="N",
            help=f"{name} images (default {default})",
        )
    gen.add_argument(
        "--size",
        default=DEFAULT_SIZE,
        metavar="WxH",
        help=f"image size; the SPEED+ camera is scaled to it (default {DEFAULT_SIZE})",
    )
    gen.add_argument("--seed", default="0", metavar="S", help="dataset seed (default 0)")
    gen.add_argument(
        "--workers",
        default=str(DEFAULT_WORKERS),
        metavar="W",
        help=f"render processes (default {DEFAULT_WORKERS}); output is identical",
    )
    gen.add_argument(
        "--corridor", action="store_true", help="approach-corridor poses instead of uniform SO(3)"
    )
    gen.add_argument("--overwrite", action="store_true", help="replace a dataset already in OUT")
    gen.add_argument("--no-sheet", action="store_true", help="do not draw OUT/contact_sheet.png")
    gen.add_argument("--quiet", action="store_true", help="no progress bar")
    sheet = parser.add_argument_group("sheet")
    sheet.add_argument(
        "--out",
        default=None,
        metavar="PNG",
        help="where to write the sheet (default ROOT/contact_sheet.png)",
    )
    sheet.add_argument(
        "--n",
        default=str(SHEET_SAMPLES),
        metavar="N",
        help=f"samples per domain (default {SHEET_SAMPLES})",
    )
    sheet.add_argument(
        "--width",
        default=str(SHEET_WIDTH_PX),
        metavar="PX",
        help=f"thumbnail width (default {SHEET_WIDTH_PX})",
    )
    parser.set_defaults(func=_dispatch)
