"""Training budgets: durations like ``2h`` or ``90m``, and the step count that fills one.

The lab trains for a wall-clock budget with a proper schedule (warm-up then cosine to the
end), so the number of optimizer steps must be known when training starts: it is the
budget times the measured rate of the real training step (:func:`steps_for_budget`),
fixed in the run's config, so a resumed run keeps its schedule.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..errors import UserError

_UNITS_S: dict[str, float] = {"s": 1.0, "m": 60.0, "min": 60.0, "h": 3600.0, "d": 86400.0}
_DURATION = re.compile(r"\s*(\d+(?:\.\d+)?)\s*(s|min|m|h|d)?\s*")


MAX_BUDGET_S = 7 * 24 * 3600.0
"""A week: a longer budget is a typo (``1000000h``), not a plan."""


def parse_duration_s(text: str) -> float:
    """``"2h"``, ``"90m"``, ``"45min"``, ``"30s"``, ``"1.5h"`` or plain seconds → seconds.

    Several parts add up (``"1h30m"``). Raises :class:`UserError` naming the text.
    """
    total, pos = 0.0, 0
    while pos < len(text):
        match = _DURATION.match(text, pos)
        if match is None or match.end() == pos:
            raise UserError(f"--budget: cannot read {text!r} as a duration (e.g. 2h, 90m, 600s)")
        total += float(match[1]) * _UNITS_S[match[2] or "s"]
        pos = match.end()
    if not 0 < total <= MAX_BUDGET_S:
        raise UserError(f"--budget must be a positive duration of at most "
                        f"{format_duration(MAX_BUDGET_S)}, got {text!r}")  # fmt: skip
    return total


def format_duration(seconds: float) -> str:
    """``5400`` → ``"1h30m"``; ``75`` → ``"1m15s"``."""
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    parts = [f"{h}h" if h else "", f"{m}m" if m else "", f"{s}s" if s or not (h or m) else ""]
    return "".join(parts)


def steps_for_budget(
    budget_s: float, seconds_per_step: float, *, min_steps: int = 1, max_steps: int | None = None
) -> int:
    """The number of optimizer steps that fill ``budget_s`` at ``seconds_per_step``."""
    if seconds_per_step <= 0:
        raise ValueError(f"seconds_per_step must be positive, got {seconds_per_step}")
    steps = max(min_steps, int(budget_s / seconds_per_step))
    return steps if max_steps is None else min(steps, max_steps)


VALIDATE_EVERY_S = 600.0
"""The lab validates every 10 minutes of its budget (``train.val_every_steps``)."""
FIRST_MARK_S = 1800.0
"""The lab's learning curve is printed at 30 min, then at each doubling (60, 120 min, …)."""


@dataclass(frozen=True)
class LabBudget:
    """A lab run's budget as turned into steps on its first start (``OUT/lab_budget.json``).

    Attributes:
        budget_s: the training budget in seconds. seconds_per_step: the calibrated rate.
        steps: the run's optimizer steps, ``⌊budget_s / seconds_per_step⌋``.
    """

    budget_s: float
    seconds_per_step: float
    steps: int

    @classmethod
    def from_rate(cls, budget_s: float, seconds_per_step: float) -> LabBudget:
        return cls(budget_s, seconds_per_step, steps_for_budget(budget_s, seconds_per_step))

    @property
    def val_every_steps(self) -> int:
        """Steps in :data:`VALIDATE_EVERY_S` of the budget (at least 1)."""
        return max(1, int(VALIDATE_EVERY_S / self.seconds_per_step))

    def marks(self) -> list[tuple[float, int]]:
        """``(seconds, step)`` of the learning-curve marks: 30 min and each doubling within
        the budget (each a multiple of :attr:`val_every_steps`, so validated), then the end."""
        out, mark = [], FIRST_MARK_S
        while mark < self.budget_s:
            step = int(mark / VALIDATE_EVERY_S) * self.val_every_steps
            if step < self.steps:
                out.append((mark, step))
            mark *= 2
        return [*out, (self.budget_s, self.steps)]

    def to_dict(self) -> dict[str, float]:
        return {"budget_s": self.budget_s, "seconds_per_step": self.seconds_per_step,
                "steps": self.steps}  # fmt: skip
