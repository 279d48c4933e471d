"""Fault handling: non-finite steps, and stop requests from the scheduler (SIGTERM/SIGUSR1).

A step whose loss or gradient norm is not finite makes no update; :class:`NonFiniteGuard`
counts these, and after ``max_in_row`` consecutive ones raises :class:`TrainingDiverged`
(the last good checkpoint is left as it is). SLURM and most cluster schedulers send
SIGTERM (or a signal chosen with ``--signal``) before pre-empting a job;
:class:`StopRequest` records it so that the loop writes a checkpoint at the next step
boundary and exits for a later ``--resume``.
"""

from __future__ import annotations

import logging
import signal
from collections.abc import Callable
from types import FrameType

from ..errors import UserError
from .checkpoint import TrainProgress

logger = logging.getLogger(__name__)


class TrainingDiverged(UserError):
    """Too many non-finite steps in a row; the message names the last good checkpoint."""


class NonFiniteGuard:
    """Counts skipped non-finite steps in ``progress`` and stops after too many in a row.

    ``last_good()`` names the last checkpoint written, for the message.
    """

    def __init__(
        self, progress: TrainProgress, max_in_row: int, last_good: Callable[[], str]
    ) -> None:
        self.progress = progress
        self.max_in_row = max_in_row
        self.last_good = last_good

    def record(self, finite: bool, loss: float) -> None:
        """Update the counters after a step; raises :class:`TrainingDiverged` when over."""
        p = self.progress
        if finite:
            p.nonfinite_in_row = 0
            return
        p.nonfinite_total += 1
        p.nonfinite_in_row += 1
        logger.warning(
            "step %d: non-finite loss or gradient (loss=%s); update skipped "
            "(%d in a row, %d in all)",
            p.step + 1, loss, p.nonfinite_in_row, p.nonfinite_total,
        )  # fmt: skip
        if p.nonfinite_in_row >= self.max_in_row:
            raise TrainingDiverged(
                f"training stopped: {p.nonfinite_in_row} non-finite steps in a row at "
                f"step {p.step} (train.max_nonfinite_in_row={self.max_in_row}); "
                f"the last good checkpoint is {self.last_good()}"
            )


class StopRequest:
    """Set when one of ``signals`` arrives; the previous handlers come back on :meth:`close`."""

    def __init__(self, signals: tuple[int, ...] = (signal.SIGTERM, signal.SIGUSR1)) -> None:
        self.requested: int | None = None
        self._previous = {}
        for sig in signals:
            try:
                self._previous[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread
                continue

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.requested = signum  # only a flag: the loop logs and acts at the step boundary

    def close(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
