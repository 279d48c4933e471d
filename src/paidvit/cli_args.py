"""Bounded numeric command-line options: every number a command takes has a range.

A count without an upper bound is a way to hang a command or exhaust its memory
(``data show --n 100000000`` builds a grid of 10⁸ samples); a real number outside its
meaning gives a silently wrong result (``data cache --region nan`` wrote an all-zero
cache). Each count option is declared with :func:`int_in` next to its ``add_argument``,
each real-valued option with :func:`number_in` naming the
:class:`~paidvit.config_bounds.Interval` declared beside the code that uses the value (the
Python API checks the same interval). A value outside the range is an argparse error
naming the option (exit status 2) before anything runs.
"""

from __future__ import annotations

import argparse
import importlib
import re
from collections.abc import Callable

from .eval.csv_text import parse_number

MAX_WORKERS = 256
"""Processes or threads any command starts for one job."""
MAX_SEED = 2**63 - 1
INTEGER = re.compile(r"[+-]?[0-9]+")
"""An integer as the command line means one: ASCII digits only."""


def int_in(low: int, high: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer in ``[low, high]``."""

    def parse(text: str) -> int:
        if INTEGER.fullmatch(text.strip()) is None:  # int() also takes 1_0 and ١٢
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}")
        value = int(text.strip(), 10)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in {low}..{high}, got {value}")
        return value

    parse.__name__ = f"integer in {low}..{high}"
    return parse


def number_in(where: str) -> Callable[[str], float]:
    """An argparse ``type``: a finite number inside the interval ``where`` names.

    ``where`` is ``"module:NAME"`` of a :class:`~paidvit.config_bounds.Interval`; it is
    imported only when the option is given (building the parser imports no torch).
    """

    def parse(text: str) -> float:
        module, name = where.split(":")
        interval = getattr(importlib.import_module(module), name)
        try:
            value = parse_number(text.strip())
        except ValueError as exc:  # "not a number" (1_0, ١٢) or "not finite" (nan, 1e999)
            raise argparse.ArgumentTypeError(f"{exc}: {text!r}") from None
        if not interval.contains(value):
            raise argparse.ArgumentTypeError(
                f"must be {interval.describe(False)}, got {text.strip()}"
            )
        return value

    parse.__name__ = "number"
    parse.interval_name = where  # type: ignore[attr-defined]  # read by the parser test
    return parse
