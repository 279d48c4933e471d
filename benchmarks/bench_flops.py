"""Achieved model FLOP/s against a dense matmul peak measured on the same machine.

Usage::

    .venv/bin/python benchmarks/bench_flops.py [--setting tiny|full] [--threads N]

FLOPs are counted by ``torch.utils.flop_counter.FlopCounterMode`` on one call of each
workload (matmuls, convolutions and attention; element-wise work is not counted, so the
achieved figure is a lower bound on the arithmetic the hardware really did). The peak is
``torch.matmul`` of two large square float32 matrices (``2 n³`` FLOPs per product), with
the same torch thread count, timed interleaved with the workloads (see ``common``).
Workloads: the PAID-ViT (G3) inference forward, and any training step handed in by the
caller (the entry point adds the G3 training step of ``bench_model``).
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable, Mapping
from typing import Any

from common import (  # first: it sets OMP_WAIT_POLICY=PASSIVE before torch loads
    SETTINGS,
    Setting,
    Timing,
    build_stage_model,
    omp_wait_policy,
    ratio,
    set_threads,
    time_interleaved,
)

# isort: split
import torch

logger = logging.getLogger(__name__)

MATMUL_TARGET_S = 0.2
"""Each timed matmul round repeats the product until it lasts about this long."""

Workload = tuple[Callable[[], object], int]
"""A callable and the FLOPs one call performs."""


def _cpu_attention_formulas() -> dict[Any, Any]:
    """FLOP formulas for the CPU flash-attention kernels, which torch's counter lacks.

    timm's ViT calls ``scaled_dot_product_attention``; on the CPU it dispatches to
    ``_scaled_dot_product_flash_attention_for_cpu`` (and its backward), whose shapes are
    those of the GPU kernels, so torch's own formulas apply.
    """
    from torch.utils import flop_counter as fc

    def forward(q, k, v, *args, out_shape=None, **kwargs) -> int:  # shapes, not tensors
        return fc.sdpa_flop_count(q, k, v)

    def backward(grad_out, q, k, v, *args, out_shape=None, **kwargs) -> int:
        return fc.sdpa_backward_flop_count(grad_out, q, k, v)

    aten = torch.ops.aten
    return {
        aten._scaled_dot_product_flash_attention_for_cpu: forward,
        aten._scaled_dot_product_flash_attention_for_cpu_backward: backward,
    }


def count_flops(fn: Callable[[], object]) -> int:
    """FLOPs of one call of ``fn`` (forward, and backward if ``fn`` runs it)."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False, custom_mapping=_cpu_attention_formulas()) as counter:
        fn()
    return int(counter.get_total_flops())


def matmul_workload(n: int, target_s: float = MATMUL_TARGET_S, seed: int = 0) -> Workload:
    """A float32 ``(n, n) @ (n, n)`` product, repeated to last about ``target_s``."""
    g = torch.Generator().manual_seed(seed)
    a, b = torch.randn(n, n, generator=g), torch.randn(n, n, generator=g)
    out = torch.empty(n, n)
    for _ in range(2):  # warm the BLAS up before calibrating
        torch.matmul(a, b, out=out)
    once = time_interleaved({"mm": lambda: torch.matmul(a, b, out=out)}, warmup=0, repeats=3)
    inner = max(1, round(target_s / once["mm"].median_s))

    def run() -> None:
        for _ in range(inner):
            torch.matmul(a, b, out=out)

    return run, inner * 2 * n**3


def forward_workload(setting: Setting) -> Workload:
    """The PAID-ViT (G3) inference forward on a batch of random crops, and its FLOPs."""
    model = build_stage_model(setting, "g3")[0].eval()
    image = torch.randn(setting.batch_size, 3, model.img_size, model.img_size)

    def run() -> None:
        with torch.no_grad():
            model(image)

    return run, count_flops(run)


def _row(timing: Timing, flops: int) -> dict[str, Any]:
    return {"flops": flops, "gflop_per_s": flops / timing.median_s / 1e9, **timing.to_dict()}


def measure_flops(setting: Setting, extra: Mapping[str, Workload] | None = None) -> dict[str, Any]:
    """Achieved GFLOP/s of each workload and its ratio to the interleaved matmul peak.

    ``extra`` adds named workloads (e.g. a training step) to the inference forward.
    Returns ``{"matmul": {...}, "workloads": {name: {..., "fraction_of_peak"}}}``.
    """
    workloads = {"g3_inference_forward": forward_workload(setting), **(extra or {})}
    matmul = matmul_workload(setting.matmul_n)
    fns = {"matmul": matmul[0], **{name: w[0] for name, w in workloads.items()}}
    timings = time_interleaved(fns, warmup=setting.warmup, repeats=setting.repeats)
    peak = _row(timings["matmul"], matmul[1])
    peak.update(n=setting.matmul_n, dtype="float32")
    rows = {}
    for name, (_, flops) in workloads.items():
        row = _row(timings[name], flops)
        row["fraction_of_peak"] = ratio(row["gflop_per_s"], peak["gflop_per_s"])
        rows[name] = row
    return {"matmul": peak, "workloads": rows}


def format_flops(result: Mapping[str, Any]) -> list[str]:
    """One line per workload: achieved GFLOP/s and the fraction of the matmul peak."""
    peak = result["matmul"]
    lines = [f"matmul peak (float32, n={peak['n']}): {peak['gflop_per_s']:.1f} GFLOP/s"]
    for name, row in result["workloads"].items():
        lines.append(
            f"{name}: {row['flops'] / 1e9:.2f} GFLOP/call in {1e3 * row['median_s']:.1f} ms "
            f"= {row['gflop_per_s']:.1f} GFLOP/s = {100 * row['fraction_of_peak']:.1f} % of peak"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--setting", choices=sorted(SETTINGS), default="tiny")
    parser.add_argument("--threads", type=int, default=None, help="default: available cores")
    args = parser.parse_args()
    threads = set_threads(args.threads)
    print(f"torch threads: {threads}, OpenMP wait policy: {omp_wait_policy()}")
    for line in format_flops(measure_flops(SETTINGS[args.setting])):
        print(line)


if __name__ == "__main__":
    main()
