"""The ``paidvit`` command line.

Each command lives beside the code it drives, in a module with a
``register(subparsers)`` function that adds its parser and sets ``func``. A
:class:`~paidvit.errors.UserError`, and a command line argparse rejects, becomes one line
on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from . import __version__
from .errors import UserError, one_line
from .files.paths import ALLOW_OUTSIDE_ROOT_ENV

COMMAND_MODULES: tuple[str, ...] = (
    "paidvit.config_cli",
    "paidvit.data.cli",
    "paidvit.synth.cli",
    "paidvit.train.cli",
    "paidvit.eval.cli",
    "paidvit.adapt.cli",
    "paidvit.inference.cli",
    "paidvit.export.cli",
    "paidvit.demo.cli",
)
"""Modules providing commands, in the order ``paidvit --help`` lists them."""


class UsageError(Exception):
    """A command line argparse rejects; printed as one line by :func:`main`."""


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` (and, inherited, its sub-parsers) whose errors are one line
    ``PROG: error: MESSAGE`` and exit status 2 instead of the usage block."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: error: {message} (see {self.prog} --help)")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="paidvit",
        description="PAID-ViT: spacecraft 6D pose estimation on SPEED+ "
        "(synthetic data, training, evaluation, inference, export).",
    )
    parser.add_argument("--version", action="version", version=f"paidvit {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument(
        "--allow-outside-root",
        action="store_true",
        help="read dataset files that label files name outside the dataset root (absolute "
        f"names, '..', symlinks leading out); the same as {ALLOW_OUTSIDE_ROOT_ENV}=1",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        print(exc, file=sys.stderr)
        return 2
    if args.allow_outside_root:  # the environment carries it to loader workers and ranks
        os.environ[ALLOW_OUTSIDE_ROOT_ENV] = "1"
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
