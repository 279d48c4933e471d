"""Shared helpers of the benchmark scripts: threads, timing, settings, machine facts, results.

Timing rule of every benchmark here: both sides of a ratio are timed in the same
process, **interleaved** (A, B, A, B, … with the order alternating every round, so that a
burst of load from another process on shared cores hits both sides alike), after
warm-up rounds, and summarised by the median over the timed rounds.

Idle threads sleep: importing this module before torch sets ``OMP_WAIT_POLICY=PASSIVE``
(unless the environment already sets it), the OpenMP counterpart of onnxruntime's
``allow_spinning = 0``. With the default (spinning) policy, on cores shared with other
processes every parallel region waits for descheduled threads: a tiny training step
measured 10–30× slower with 2 threads than with 1 here (load average ≈ 13 on 2 cores),
while with passive waiting 2 threads are as fast as 1 or faster. ``benchmarks/run.py``
imports this module first; a script that imports torch before it keeps OpenMP's default,
and :func:`machine_info` says which policy applied.

The scripts in ``benchmarks/`` import this module as ``common`` (a script's own folder
is first on ``sys.path``); nothing here is part of the ``paidvit`` package.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

_TORCH_LOADED_FIRST = "torch" in sys.modules
_OMP_PRESET = "OMP_WAIT_POLICY" in os.environ
OMP_WAIT_POLICY = os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

REPO_ROOT = Path(__file__).resolve().parents[1]
CONFIGS = REPO_ROOT / "configs"
RESULTS_DIR = REPO_ROOT / "benchmarks" / "results"

# --- timing --------------------------------------------------------------------------


@dataclass
class Timing:
    """Wall-clock seconds of the timed rounds of one callable (warm-up excluded)."""

    samples_s: list[float]

    @property
    def median_s(self) -> float:
        return statistics.median(self.samples_s)

    @property
    def min_s(self) -> float:
        return min(self.samples_s)

    @property
    def spread(self) -> float:
        """(max − min) / median of the timed rounds: how steady the machine was."""
        return (max(self.samples_s) - self.min_s) / self.median_s

    def rate(self, items: float) -> float:
        """Items per second at the median time (``items`` processed per call)."""
        return items / self.median_s

    def to_dict(self) -> dict[str, Any]:
        return {
            "median_s": self.median_s,
            "min_s": self.min_s,
            "spread": self.spread,
            "samples_s": self.samples_s,
        }


def time_interleaved(
    fns: Mapping[str, Callable[[], object]], *, warmup: int, repeats: int
) -> dict[str, Timing]:
    """Time several callables in alternating rounds; returns a :class:`Timing` per name.

    Each round calls every function once; the order is reversed every other round.
    The first ``warmup`` rounds are not recorded. Functions must do their own device
    synchronisation if they launch asynchronous work (everything here runs on the CPU).
    """
    if repeats < 1 or warmup < 0:
        raise ValueError("need repeats >= 1 and warmup >= 0")
    names = list(fns)
    samples: dict[str, list[float]] = {name: [] for name in names}
    for round_ in range(warmup + repeats):
        for name in names if round_ % 2 == 0 else reversed(names):
            start = time.perf_counter()
            fns[name]()
            elapsed = time.perf_counter() - start
            if round_ >= warmup:
                samples[name].append(elapsed)
    return {name: Timing(s) for name, s in samples.items()}


def ratio(numerator: float, denominator: float) -> float:
    """``numerator / denominator`` (NaN when the denominator is 0)."""
    return numerator / denominator if denominator else float("nan")


def round_ratios(
    numerator_s: list[float], denominator_s: list[float], scale: float = 1.0
) -> list[float]:
    """``scale · a_i / b_i`` for each interleaved round ``i`` of two sides' timings.

    The rounds are paired (both sides ran back to back), so a burst of load on shared
    cores mostly cancels in each round's ratio; their range says how far to trust the
    ratio of the medians.
    """
    if len(numerator_s) != len(denominator_s):
        raise ValueError("the two sides have different numbers of rounds")
    return [scale * a / b for a, b in zip(numerator_s, denominator_s, strict=True)]


# --- threads and machine --------------------------------------------------------------


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask, else ``os.cpu_count()``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def set_threads(threads: int | None) -> int:
    """Set torch's intra-op thread count (default: the available cores); returns it."""
    import torch

    n = threads or available_cores()
    torch.set_num_threads(n)
    return torch.get_num_threads()


def cpu_model() -> str:
    """The CPU model name (``/proc/cpuinfo`` on Linux, else :func:`platform.processor`)."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        match = re.search(r"^model name\s*:\s*(.+)$", cpuinfo.read_text(), re.MULTILINE)
        if match:
            return match.group(1).strip()
    return platform.processor() or platform.machine()


def load_average() -> list[float] | None:
    """The 1, 5 and 15 minute load averages (None where the OS has none)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def git_revision() -> str | None:
    """``<sha>`` or ``<sha>+dirty`` of the working tree, None outside git."""
    try:
        run = dict(cwd=REPO_ROOT, capture_output=True, text=True, timeout=10, check=True)
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], **run).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], **run)
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{sha}+dirty" if dirty.stdout.strip() else sha


def omp_wait_policy() -> str:
    """The OpenMP wait policy torch runs with (see the module docstring)."""
    if _TORCH_LOADED_FIRST and not _OMP_PRESET:
        return "OpenMP's default (torch was imported before benchmarks/common.py)"
    return OMP_WAIT_POLICY


def machine_info(threads: int) -> dict[str, Any]:
    """Facts that a reader needs to judge the numbers: CPU, cores, versions, threads, load."""
    import torch

    try:
        import onnxruntime

        ort_version: str | None = onnxruntime.__version__
    except ImportError:
        ort_version = None
    return {
        "date_utc": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "cpu": cpu_model(),
        "logical_cpus": os.cpu_count(),
        "available_cores": available_cores(),
        "torch_threads": threads,
        "omp_wait_policy": omp_wait_policy(),
        "torch": torch.__version__,
        "onnxruntime": ort_version,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "git": git_revision(),
        "load_average_start": load_average(),
    }


# --- settings -------------------------------------------------------------------------

SettingName = Literal["tiny", "full"]


@dataclass(frozen=True)
class Setting:
    """What one benchmark run measures: model size, batch, repeats.

    Attributes:
        name: ``tiny`` (CI smoke run) or ``full`` (the paper's backbone and batch).
        overrides: ``--set`` overrides applied on top of ``configs/g0.yaml`` /
            ``configs/g3.yaml`` (backbone, input size, heads, batch).
        batch_size: images per step (per GPU in the paper's protocol).
        warmup, repeats: untimed and timed rounds of each interleaved comparison.
        matmul_n: side of the square float32 matrices of the matmul peak.
        loader_samples: training images loaded per round of the loader measurement.
    """

    name: SettingName
    overrides: tuple[str, ...]
    batch_size: int
    warmup: int
    repeats: int
    matmul_n: int
    loader_samples: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


SETTINGS: dict[str, Setting] = {
    "tiny": Setting(
        name="tiny",
        overrides=(
            "model.backbone.name=vit_tiny_patch16_224",
            "model.backbone.img_size=64",
            "model.backbone.drop_path_rate=0.0",
            "model.pose_head.hidden_dim=128",
            "model.pose_head.blocks=1",
            "train.batch_size=8",
        ),
        batch_size=8,
        warmup=1,
        repeats=3,
        matmul_n=512,
        loader_samples=8,
    ),
    "full": Setting(
        name="full",
        overrides=("model.backbone.name=vit_base_patch16_224", "model.backbone.img_size=224"),
        batch_size=24,
        warmup=1,
        repeats=5,
        matmul_n=2048,
        loader_samples=24,
    ),
}
"""``tiny``: ViT-Ti/16 at 64×64, batch 8 (seconds). ``full``: ViT-B/16 at 224, batch 24."""


def stage_config(setting: Setting, stage: str = "g3", *extra: str):
    """The :class:`paidvit.config.Config` of ``configs/<stage>.yaml`` (``g0`` … ``g3``,
    ``t1_raw_z``, …) at this setting, with ``extra`` ``key=value`` overrides last.

    The backbone starts from random weights (speed does not depend on them, and a
    benchmark never downloads)."""
    from paidvit.config import load_config

    overrides = [*setting.overrides, "model.backbone.pretrained=false", *extra]
    return load_config(CONFIGS / f"{stage}.yaml", overrides)


def build_stage_model(setting: Setting, stage: str = "g3", *extra: str, seed: int = 0):
    """``(model, cfg)``: the random-init PAID-ViT of :func:`stage_config`, seeded, on the CPU."""
    import torch

    from paidvit.data import ILLUM_TARGET_NAMES
    from paidvit.models import build_model

    cfg = stage_config(setting, stage, *extra)
    torch.manual_seed(seed)
    return build_model(cfg.model, len(ILLUM_TARGET_NAMES)), cfg


# --- results --------------------------------------------------------------------------


def write_json(result: Mapping[str, Any], out_dir: Path, stem: str) -> Path:
    """Write ``result`` to ``out_dir/<stem>-<UTC timestamp>.json``; returns the path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    stamp = dt.datetime.now(dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    path = out_dir / f"{stem}-{stamp}.json"
    path.write_text(json.dumps(result, indent=2, default=str) + "\n")
    return path


def replace_section(text: str, name: str, body: str) -> str:
    """``text`` with the part between ``<!-- bench:NAME:start -->`` and ``…:end -->`` replaced.

    The markers are kept; when they are missing, the marked section is inserted before
    the first ``## `` heading (after the title and its introduction), or appended when
    there is none. Everything outside the markers is untouched.
    """
    start, end = f"<!-- bench:{name}:start -->", f"<!-- bench:{name}:end -->"
    block = f"{start}\n{body.strip()}\n{end}\n"
    i, j = text.find(start), text.find(end)
    if i >= 0 and j > i:
        tail = text[j + len(end) :]
        return text[:i] + block + (tail[1:] if tail.startswith("\n") else tail)
    if i >= 0 or j >= 0:
        raise ValueError(f"unbalanced {name!r} markers in the document")
    match = re.search(r"^## ", text, re.MULTILINE)
    if match is None:
        head = text.rstrip("\n")
        return f"{head}\n\n{block}" if head else block
    return text[: match.start()] + block + "\n" + text[match.start() :]
