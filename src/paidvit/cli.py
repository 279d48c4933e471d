"""The ``paidvit`` command line.

Each command lives beside the code it drives, in a module with a
``register(subparsers)`` function that adds its parser and sets ``func``. A
:class:`~paidvit.errors.UserError` becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from . import __version__
from .errors import UserError, one_line

COMMAND_MODULES: tuple[str, ...] = (
    "paidvit.config_cli",
    "paidvit.data.cli",
    "paidvit.synth.cli",
    "paidvit.train.cli",
    "paidvit.eval.cli",
    "paidvit.inference.cli",
    "paidvit.export.cli",
    "paidvit.demo.cli",
)
"""Modules providing commands, in the order ``paidvit --help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="paidvit",
        description="PAID-ViT: spacecraft 6D pose estimation on SPEED+ "
        "(synthetic data, training, evaluation, inference, export).",
    )
    parser.add_argument("--version", action="version", version=f"paidvit {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        result = args.func(args)
    except UserError as exc:
        print(f"paidvit {args.command}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"paidvit {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
