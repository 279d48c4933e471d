"""The valid values of every config field, declared next to the field in the schema.

A schema field carries its range in its dataclass metadata, through the helpers below::

    epochs: int = ranged(90, ge=1)
    base_lr: float = ranged(1e-4, gt=0.0)
    precision: str = choice("auto", ("auto", "fp32", "bf16"))
    domains: list[str] = each_of(lambda: ["validation"], DOMAIN_NAMES)
    root: str | None = text(None)
    params: list[str] = texts(lambda: ["backbone.*norm*"], "name pattern")

Every float must be finite (no NaN, no ±inf) on top of its interval; ``None`` is valid
exactly where the type says ``| None``. A field holding a nested dataclass may narrow the
ranges of that dataclass's fields (``inner(factory, low=Interval(...))``: one
``TransformConfig`` class, a different strength range per transform), and a dataclass
may list field pairs that must be ordered (``ORDERED = (("low", "high"),)``). Booleans
need no declaration; every other leaf must have one (a test walks the schema).

:func:`field_problems` and :func:`order_problems` walk a config object and yield
``(dotted key, what is wrong)``; :func:`range_table` renders the declarations (``paidvit
config ranges``, docs/reliability.md).
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cache
from typing import Any

RANGE = "paidvit_range"
"""The dataclass-metadata key of a field's declaration."""


@dataclass(frozen=True)
class Interval:
    """A number in ``[low, high]``; ``low_open`` / ``high_open`` exclude the end points."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    def contains(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def describe(self, integer: bool) -> str:
        kind = "an integer" if integer else "a finite number"
        lo, hi = _number(self.low), _number(self.high)
        if math.isinf(self.low) and math.isinf(self.high):
            return kind
        if math.isinf(self.high):
            return f"{kind} {'>' if self.low_open else '>='} {lo}"
        if math.isinf(self.low):
            return f"{kind} {'<' if self.high_open else '<='} {hi}"
        return (
            f"{kind} in {'(' if self.low_open else '['}{lo}, {hi}{')' if self.high_open else ']'}"
        )


@dataclass(frozen=True)
class Choice:
    """One of ``options``; with ``each``, a list whose every element is one of them."""

    options: tuple[str, ...]
    each: bool = False

    def contains(self, value: Any) -> bool:
        if self.each:
            return isinstance(value, list) and all(v in self.options for v in value)
        return value in self.options

    def describe(self) -> str:
        listed = ", ".join(self.options)
        return f"a list of {{{listed}}}" if self.each else f"one of {{{listed}}}"


@dataclass(frozen=True)
class Text:
    """A non-empty string without NUL bytes (a path, a model name), matching ``pattern``;
    with ``each``, a non-empty list of such strings."""

    pattern: str | None = None
    hint: str = "a non-empty string"
    each: bool = False

    def _one(self, value: Any) -> bool:
        if not isinstance(value, str) or not value or "\0" in value:
            return False
        return self.pattern is None or re.fullmatch(self.pattern, value) is not None

    def contains(self, value: Any) -> bool:
        if self.each:
            return isinstance(value, list) and bool(value) and all(map(self._one, value))
        return self._one(value)

    def describe(self) -> str:
        return f"a non-empty list of {self.hint}s" if self.each else self.hint


Range = Interval | Choice | Text


def _number(x: float) -> str:
    return f"{int(x)}" if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


# --- declaring ------------------------------------------------------------------------


def ranged(
    default: float | None,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
) -> Any:
    """A numeric field: ``ge``/``gt`` the lower bound (closed/open), ``le``/``lt`` the upper."""
    if ge is not None and gt is not None or le is not None and lt is not None:
        raise TypeError("give one lower bound (ge or gt) and one upper bound (le or lt)")
    low = gt if gt is not None else ge if ge is not None else -math.inf
    high = lt if lt is not None else le if le is not None else math.inf
    rng = Interval(float(low), float(high), low_open=gt is not None, high_open=lt is not None)
    return field(default=default, metadata={RANGE: rng})


def choice(default: str, options: tuple[str, ...]) -> Any:
    """A string field taking one of ``options``."""
    return field(default=default, metadata={RANGE: Choice(tuple(options))})


def each_of(factory: Callable[[], list[str]], options: tuple[str, ...]) -> Any:
    """A list-of-strings field whose elements are each one of ``options``."""
    return field(default_factory=factory, metadata={RANGE: Choice(tuple(options), each=True)})


def text(default: str | None, pattern: str | None = None, hint: str | None = None) -> Any:
    """A free string field (path, name), optionally matching the regular expression."""
    rng = Text(pattern, hint or ("a non-empty string" if pattern is None else pattern))
    return field(default=default, metadata={RANGE: rng})


def texts(factory: Callable[[], list[str]], hint: str = "non-empty string") -> Any:
    """A non-empty list-of-strings field (e.g. name patterns)."""
    return field(default_factory=factory, metadata={RANGE: Text(None, hint, each=True)})


def inner(factory: Callable[[], Any], **ranges: Range) -> Any:
    """A nested-dataclass field whose named fields get these ranges instead of their own."""
    return field(default_factory=factory, metadata={RANGE: dict(ranges)})


# --- walking --------------------------------------------------------------------------


@dataclass(frozen=True)
class Leaf:
    """One declared field of the schema: its dotted key, type and effective range."""

    key: str
    base_type: type
    optional: bool
    range: Range | None
    default: Any


def _split_type(hint: Any) -> tuple[type, bool]:
    args = typing.get_args(hint)
    if type(None) in args:
        (base,) = (a for a in args if a is not type(None))
        return typing.get_origin(base) or base, True
    return typing.get_origin(hint) or hint, False


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def schema_leaves(
    cls: type, prefix: str = "", narrowed: dict | None = None, defaults: Any = None
) -> Iterator[Leaf]:
    """Every leaf field of the dataclass schema ``cls``, depth first, in declaration order.

    ``narrowed`` and ``defaults`` come from the parent field (its ``inner`` ranges and
    its default instance).
    """
    hints = _hints(cls)
    defaults = cls() if defaults is None else defaults
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        base, optional = _split_type(hints[f.name])
        declared = (narrowed or {}).get(f.name, f.metadata.get(RANGE))
        default = getattr(defaults, f.name)
        if dataclasses.is_dataclass(base):
            yield from schema_leaves(base, f"{key}.", declared, default)
        else:
            yield Leaf(key, base, optional, declared, default)


def _value_problem(leaf: Leaf, value: Any) -> str | None:
    if value is None:
        return None if leaf.optional else "must be set"
    rng = leaf.range
    if rng is None or leaf.base_type is bool:
        return None
    if rng.contains(value):
        return None
    if isinstance(rng, Interval):
        return f"must be {rng.describe(leaf.base_type is int)}, got {value!r}"
    if isinstance(rng, Choice) and rng.each and isinstance(value, list):
        bad = next(v for v in value if v not in rng.options)
        return f"must be {rng.describe()}, got {bad!r} in {value!r}"
    return f"must be {rng.describe()}, got {value!r}"


def get_dotted(obj: Any, key: str) -> Any:
    for name in key.split("."):
        obj = getattr(obj, name)
    return obj


def field_problems(cfg: Any) -> Iterator[tuple[str, str]]:
    """``(dotted key, problem)`` for every field of ``cfg`` outside its declared range."""
    for leaf in schema_leaves(type(cfg)):
        problem = _value_problem(leaf, get_dotted(cfg, leaf.key))
        if problem is not None:
            yield leaf.key, problem


def order_problems(cfg: Any, prefix: str = "") -> Iterator[tuple[str, str]]:
    """``(dotted key, problem)`` for every declared ``ORDERED`` pair that is out of order."""
    for low, high in getattr(type(cfg), "ORDERED", ()):
        a, b = getattr(cfg, low), getattr(cfg, high)
        if a > b:
            yield f"{prefix}{low}", f"({a!r}) must not exceed '{prefix}{high}' ({b!r})"
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            yield from order_problems(value, f"{prefix}{f.name}.")


# --- documenting ----------------------------------------------------------------------


def describe_leaf(leaf: Leaf) -> str:
    """The valid values of one leaf in words."""
    if leaf.base_type is bool:
        text_ = "true or false"
    elif leaf.range is None:
        text_ = "(undeclared)"
    elif isinstance(leaf.range, Interval):
        text_ = leaf.range.describe(leaf.base_type is int)
    else:
        text_ = leaf.range.describe()
    return f"{text_}, or null" if leaf.optional else text_


def _yaml_scalar(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return "[" + ", ".join(_yaml_scalar(v) for v in value) + "]"
    return str(value)


def range_table(cls: type) -> str:
    """A Markdown table of every leaf: key, type, default and valid values."""
    rows = ["| key | type | default | valid values |", "| --- | --- | --- | --- |"]
    for leaf in schema_leaves(cls):
        kind = leaf.base_type.__name__ + (" or null" if leaf.optional else "")
        default = _yaml_scalar(leaf.default)
        valid = describe_leaf(leaf).replace("|", "\\|")
        rows.append(f"| `{leaf.key}` | {kind} | `{default}` | {valid} |")
    return "\n".join(rows) + "\n"
