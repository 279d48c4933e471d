"""The cell rules of every CSV paidvit writes and reads.

* **Numbers** are what the Kelvins format means by a number: an ASCII decimal float,
  ``[+-]digits[.digits][(e|E)[+-]digits]`` (``1``, ``-0.5``, ``.5``, ``1e-3``). Python's
  ``float()`` also takes ``1_0``, non-ASCII digits (``١``), ``nan``, ``infinity`` and
  surrounding whitespace; :func:`parse_number` takes none of them.
* **Finite**: writers refuse NaN and ±inf (:func:`format_number`), so a file paidvit
  wrote always passes its own reader.
* **Formulas**: a text cell of a human-facing CSV (``predictions.csv``) that starts with
  ``=``, ``+``, ``-``, ``@``, a tab or a carriage return is run as a formula by
  spreadsheets; :func:`neutralise` prefixes it with ``'`` and :func:`restore` removes
  that prefix on reading (a cell that starts with ``'`` is prefixed too, so the pair is
  exact). The Kelvins submission stays the exact Kelvins format instead and is never
  altered (:mod:`paidvit.eval.kelvins`).
"""

from __future__ import annotations

import math
import re

NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
"""The strict ASCII float grammar (the whole cell)."""
FORMULA_LEADS: tuple[str, ...] = ("=", "+", "-", "@", "\t", "\r")
"""First characters that make a spreadsheet evaluate a cell."""
ESCAPE = "'"
"""The prefix that makes a spreadsheet show a cell as text."""


def parse_number(text: str) -> float:
    """A finite float from a cell in the strict grammar.

    Raises ValueError ``"not a number"`` or ``"not finite"`` (``1e999``, ``nan``, ``inf``).
    """
    if NUMBER.fullmatch(text) is None:
        spelled = text.strip().lstrip("+-").lower()
        raise ValueError("not finite" if spelled in ("nan", "inf", "infinity") else "not a number")
    value = float(text)
    if not math.isfinite(value):
        raise ValueError("not finite")
    return value


def format_number(value: float) -> str:
    """The shortest round-trip text of a finite float; ValueError for NaN or ±inf."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"not finite ({value})")
    return repr(value)


def neutralise(cell: str) -> str:
    """A text cell a spreadsheet shows as text (``'`` before a formula-leading cell)."""
    return ESCAPE + cell if cell.startswith((*FORMULA_LEADS, ESCAPE)) else cell


def restore(cell: str) -> str:
    """Inverse of :func:`neutralise`."""
    return cell[len(ESCAPE) :] if cell.startswith(ESCAPE) else cell
