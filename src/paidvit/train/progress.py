"""The rank-0 progress bar: batches done of the run, loss, LR, images/s and ETA (tqdm).

On a terminal it refreshes every second; in a log file (SLURM output) every 60 s, so
the file stays readable. Other ranks get an inert bar.
"""

from __future__ import annotations

import sys

from tqdm import tqdm


class ProgressBar:
    """A tqdm bar over the run's batches, ``initial`` of ``total`` already done."""

    def __init__(self, total: int, initial: int, enabled: bool) -> None:
        self._bar = None
        if enabled:
            interactive = sys.stderr.isatty()
            self._bar = tqdm(
                total=total, initial=initial, unit="batch", desc="train", dynamic_ncols=True,
                mininterval=1.0 if interactive else 60.0, file=sys.stderr,
            )  # fmt: skip

    def update(self, n: int = 1) -> None:
        if self._bar is not None:
            self._bar.update(n)

    def postfix(self, loss: float, lr: float, img_s: float) -> None:
        if self._bar is not None:
            self._bar.set_postfix(
                loss=f"{loss:.4f}", lr=f"{lr:.2e}", img_s=f"{img_s:.1f}", refresh=False
            )

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
