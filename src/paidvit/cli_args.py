"""Bounded numeric command-line options: every count a command takes has a range.

A count without an upper bound is a way to hang a command or exhaust its memory
(``data show --n 100000000`` builds a grid of 10⁸ samples). Each count option is
declared with :func:`int_in` next to its ``add_argument``; a value outside the range is
an argparse error naming the option (exit status 2) before anything runs.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

MAX_WORKERS = 256
"""Processes or threads any command starts for one job."""
MAX_SEED = 2**63 - 1


def int_in(low: int, high: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer in ``[low, high]``."""

    def parse(text: str) -> int:
        try:
            value = int(text.strip(), 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in {low}..{high}, got {value}")
        return value

    parse.__name__ = f"integer in {low}..{high}"
    return parse
