"""Per-stage wall-clock timings of the inference pipeline, in milliseconds."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

import torch


class StageTimer:
    """Accumulates the wall time of named stages: ``with timer("pass1"): ...``.

    On a CUDA device the stream is synchronised at both ends of a stage, so GPU work is
    charged to the stage that launched it. ``ms`` maps stage name → milliseconds (a stage
    entered twice accumulates).
    """

    def __init__(self, device: torch.device | str | None = None) -> None:
        self.sync = device is not None and torch.device(device).type == "cuda"
        self.ms: dict[str, float] = {}

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        if self.sync:
            torch.cuda.synchronize()
        start = time.perf_counter()
        try:
            yield
        finally:
            if self.sync:
                torch.cuda.synchronize()
            elapsed = 1e3 * (time.perf_counter() - start)
            self.ms[stage] = self.ms.get(stage, 0.0) + elapsed

    @property
    def total_ms(self) -> float:
        return sum(self.ms.values())
