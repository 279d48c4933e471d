"""What ``gpu_check.py`` runs: the plan (full or smoke), the shared context, the sections.

A section is a function ``fn(ctx, record)`` that fills ``record`` (JSON-able) as it goes,
so that what it measured before a time-out or an error is kept. ``needs`` names the
``ctx.state`` entries an earlier section must have left (the generated dataset, the
training run); ``child`` runs it in its own process.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from common import available_cores

FULL_MODEL = ("model.backbone.img_size=224",)
"""The configs' own backbone (ViT-B/16, configs/base.yaml) at 224 px."""
SMOKE_MODEL = (
    "model.backbone.name=test_vit", "model.backbone.img_size=32",
    "model.backbone.drop_path_rate=0.0", "model.pose_head.hidden_dim=64",
    "model.pose_head.blocks=1", "model.mask_channels=16",
)  # fmt: skip
"""timm's 0.4 M-parameter test ViT (patch 16, width 64, 6 blocks) at 32 px."""


class SectionTimeout(Exception):
    """A section (or a part of one) ran past its time limit."""


@contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`SectionTimeout` in this (main) thread after ``seconds``."""

    def expire(signum: int, frame: object) -> None:
        raise SectionTimeout(f"time limit of {seconds:.0f} s reached")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, max(seconds, 0.01))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@dataclass(frozen=True)
class Plan:
    """Sizes, counts and time limits of one check (see :meth:`full_plan`, :meth:`smoke_plan`)."""

    smoke: bool
    device: str
    model_overrides: tuple[str, ...]
    batches: tuple[int, ...]
    fp32_batch: int
    warmup_steps: int
    timed_steps: int
    matmul_n: int
    image_size: tuple[int, int]
    n_train: int
    n_val: int
    synth_workers: int
    loader_workers: int
    loader_batch: int
    loader_timed_batches: int
    train_steps: int
    kill_after_step: int
    log_every_steps: int
    compile_backend: str
    budget_s: float
    limits: tuple[tuple[str, float], ...]

    def limit(self, name: str) -> float:
        return dict(self.limits)[name]

    @property
    def overrides(self) -> tuple[str, ...]:
        """The model overrides, random init (no weights are ever downloaded here)."""
        return (*self.model_overrides, "model.backbone.pretrained=false")

    @classmethod
    def full_plan(cls) -> Plan:
        """ViT-B/16 at 224 on one GPU, within 470 s."""
        workers = max(1, available_cores() - 2)
        return cls(
            smoke=False, device="cuda", model_overrides=FULL_MODEL, batches=(24, 64),
            fp32_batch=24, warmup_steps=3, timed_steps=10, matmul_n=8192,
            image_size=(1920, 1200), n_train=960, n_val=48, synth_workers=workers,
            loader_workers=workers, loader_batch=24, loader_timed_batches=30,
            train_steps=300, kill_after_step=100, log_every_steps=10, compile_backend="inductor",
            budget_s=470.0,
            limits=(("environment", 30), ("steps", 150), ("agreement", 40), ("synth", 90),
                    ("loader", 75), ("train", 180), ("export", 90), ("compile", 260)),
        )  # fmt: skip

    @classmethod
    def smoke_plan(cls) -> Plan:
        """The same code paths on the CPU with a tiny model and set (about a minute)."""
        return cls(
            smoke=True, device="cpu", model_overrides=SMOKE_MODEL, batches=(2, 4), fp32_batch=2,
            warmup_steps=0, timed_steps=1, matmul_n=256, image_size=(320, 200), n_train=16,
            n_val=4, synth_workers=1, loader_workers=2, loader_batch=4, loader_timed_batches=3,
            train_steps=6, kill_after_step=2, log_every_steps=1, compile_backend="eager",
            budget_s=240.0,
            limits=tuple((name, 90.0) for name in SECTION_NAMES),
        )  # fmt: skip


@dataclass
class Context:
    """What every section gets: the plan, a work folder, and what earlier sections left."""

    plan: Plan
    work: Path
    state: dict[str, Any] = field(default_factory=dict)
    deadline: float = math.inf
    """``time.monotonic()`` at which the running section's time is up."""
    flush: Callable[[dict[str, Any]], None] | None = field(default=None, compare=False)
    """Where a section run in a child process saves its record as it goes (else None)."""

    def save(self, record: dict[str, Any]) -> None:
        """Keep what ``record`` holds so far (in a child process: on disk, for the parent)."""
        if self.flush is not None:
            self.flush(record)

    def remaining(self) -> float:
        """Seconds left to the running section (what its subprocesses may take)."""
        return max(1.0, self.deadline - time.monotonic())

    @property
    def device(self):
        import torch

        return torch.device(self.plan.device)

    @classmethod
    @contextmanager
    def create(cls, plan: Plan, work: Path | None) -> Iterator[Context]:
        """A context over ``work`` (kept), or over a temporary folder removed afterwards."""
        if work is not None:
            work.mkdir(parents=True, exist_ok=True)
            yield cls(plan, work)
            return
        with tempfile.TemporaryDirectory(prefix="gpu-check-") as tmp:
            yield cls(plan, Path(tmp))

    def to_dict(self) -> dict[str, Any]:
        return {"plan": dataclasses.asdict(self.plan), "work": str(self.work),
                "state": self.state, "deadline": self.deadline}  # fmt: skip

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Context:
        plan = {k: tuple(map(tuple, v)) if k == "limits" else tuple(v) if isinstance(v, list)
                else v for k, v in data["plan"].items()}  # fmt: skip
        return cls(Plan(**plan), Path(data["work"]), dict(data["state"]), data["deadline"])


@dataclass(frozen=True)
class Section:
    name: str
    fn: Callable[[Context, dict[str, Any]], None]
    needs: tuple[str, ...] = ()
    child: bool = False
    min_s: float = 5.0
    """Seconds of budget left below which the section is skipped."""


def _sections() -> dict[str, Section]:
    from gpu_model import agreement, compiled_steps, environment, steps
    from gpu_pipeline import export, loader, synth, train

    return {s.name: s for s in (
        Section("environment", environment),
        Section("steps", steps, min_s=20),
        Section("agreement", agreement),
        Section("synth", synth, min_s=15),
        Section("loader", loader, needs=("data_root",), min_s=15),
        Section("train", train, needs=("data_root",), min_s=30),
        Section("export", export, needs=("train_run",), min_s=15),
        Section("compile", compiled_steps, child=True, min_s=30),
    )}  # fmt: skip


SECTION_NAMES = ("environment", "steps", "agreement", "synth", "loader", "train", "export",
                 "compile")  # fmt: skip
SECTIONS = _sections()
