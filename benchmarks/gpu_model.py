"""The model sections of the GPU check: environment, training steps, bf16/fp32 agreement,
``torch.compile``. Training steps are what :class:`paidvit.train.Trainer` does per
batch minus the data: the objective under autocast, backward, gradient clipping, AdamW,
the EMA update, and the loss read back to the host."""

from __future__ import annotations

import math
import platform
import re
import shutil
import subprocess
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from common import CONFIGS, available_cores

if TYPE_CHECKING:
    from gpu_sections import Context

BF16_DENSE_TFLOPS: tuple[tuple[str, str, float], ...] = (
    (r"\bGH200\b", "GH200", 989.4), (r"\bH200 NVL\b", "H200 NVL", 835.5),
    (r"\bH200\b", "H200 SXM", 989.4), (r"\bH100 NVL\b", "H100 NVL", 835.5),
    (r"\bH100 PCIe\b", "H100 PCIe", 756.5), (r"\bH100\b", "H100 SXM", 989.4),
    (r"\bB200\b", "B200", 2250.0), (r"\bA100\b", "A100", 312.0), (r"\bL40S\b", "L40S", 362.05),
    (r"\bL40\b", "L40", 181.05), (r"\bL4\b", "L4", 121.0), (r"\bA10\b", "A10", 125.0),
)  # fmt: skip
"""(device-name pattern, card, dense bf16 tensor TFLOP/s without sparsity, from NVIDIA's
datasheets), first match wins: the MFU denominators."""


def bf16_peak(gpu_name: str | None) -> tuple[float | None, str]:
    """``(TFLOP/s, card)`` of a device name, or ``(None, why)`` for an unknown card."""
    if gpu_name is None:
        return None, "no GPU"
    for pattern, card, tflops in BF16_DENSE_TFLOPS:
        if re.search(pattern, gpu_name, re.IGNORECASE):
            return tflops, card
    return None, f"unknown card {gpu_name!r}: no dense bf16 peak in gpu_model.BF16_DENSE_TFLOPS"


def _driver_version() -> str | None:
    if shutil.which("nvidia-smi") is None:
        return None
    cmd = ["nvidia-smi", "--query-gpu=driver_version", "--format=csv,noheader"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=20, check=False)
    return out.stdout.strip().splitlines()[0] if out.returncode == 0 and out.stdout else None


def sync(device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _matmul_tflops(device, n: int, dtype) -> float:
    """Achieved TFLOP/s of an ``n × n`` matrix product (median of 5 after 2 warm-ups)."""
    import torch

    a, b = (torch.randn(n, n, device=device, dtype=dtype) for _ in range(2))
    times = []
    for i in range(7):
        sync(device)
        start = time.perf_counter()
        a @ b
        sync(device)
        if i >= 2:
            times.append(time.perf_counter() - start)
    return 2 * n**3 / sorted(times)[len(times) // 2] / 1e12


def environment(ctx: Context, record: dict[str, Any]) -> None:
    """GPU, driver, versions, host cores, the dense bf16 peak and a bf16 matmul's rate."""
    import torch

    record.update(torch=torch.__version__, cuda=torch.version.cuda,
                  cudnn=torch.backends.cudnn.version(), python=platform.python_version(),
                  host_cores=available_cores(), device=ctx.plan.device)  # fmt: skip
    gpu = None
    if ctx.device.type == "cuda":
        props = torch.cuda.get_device_properties(ctx.device)
        gpu = props.name
        record.update(
            gpu=gpu, capability=f"{props.major}.{props.minor}", driver=_driver_version(),
            memory_gib=props.total_memory / 2**30, multiprocessors=props.multi_processor_count,
        )  # fmt: skip
    peak, card = bf16_peak(gpu)
    record.update(gpu=gpu, bf16_peak_tflops=peak, card=card)
    dtype = torch.bfloat16 if ctx.device.type == "cuda" else torch.float32
    record["matmul_tflops"] = _matmul_tflops(ctx.device, ctx.plan.matmul_n, dtype)
    record["matmul"] = f"{ctx.plan.matmul_n}³ {str(dtype).removeprefix('torch.')}"
    ctx.state["bf16_peak_tflops"] = peak


def _stage_model(ctx: Context, stage: str, batch: int):
    """``(model, cfg)``: the random-init model of ``configs/<stage>.yaml`` on the device."""
    import torch

    from paidvit.config import load_config
    from paidvit.data import ILLUM_TARGET_NAMES
    from paidvit.models import build_model

    cfg = load_config(CONFIGS / f"{stage}.yaml", [*ctx.plan.overrides, f"train.batch_size={batch}"])
    torch.manual_seed(0)
    return build_model(cfg.model, len(ILLUM_TARGET_NAMES)).to(ctx.device), cfg


def _batch(ctx: Context, model, cfg, batch: int):
    from paidvit.data import ILLUM_TARGET_NAMES
    from paidvit.models.synthetic import synthetic_batch

    return synthetic_batch(
        batch, img_size=model.img_size, mask_size=model.mask_size[0],
        num_illum=len(ILLUM_TARGET_NAMES), weak=cfg.data.paired_views,
        rotated=cfg.data.se2_view, rotation_target=cfg.model.rotation_target,
    ).to(ctx.device)  # fmt: skip


def train_step(ctx: Context, model, cfg, precision: str, backend: str | None) -> Callable:
    """``step(batch) → loss``: one training update as the trainer makes it (no DDP)."""
    import torch

    from paidvit.losses import PaidVitObjective
    from paidvit.train.optim import build_ema, build_optimizer
    from paidvit.train.runtime import AutocastForward

    net = torch.compile(model, backend=backend) if backend else model
    dtype = torch.bfloat16 if precision == "bf16" else None
    forward = AutocastForward(net, ctx.device, dtype)
    objective = PaidVitObjective(cfg.loss, cfg.model)
    optimizer = build_optimizer(model, cfg.train, cfg.train.base_lr)
    ema = build_ema(model, cfg.train)

    def step(batch) -> float:
        out = objective(forward, batch)
        optimizer.zero_grad(set_to_none=True)
        out.total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.train.clip_grad_norm)
        optimizer.step()
        if ema is not None:
            ema.update(model)
        return float(out.total.detach())

    return step


def measure_step(
    ctx: Context, stage: str, batch: int, precision: str, backend: str | None = None
) -> dict[str, Any]:
    """Images/s, peak memory, FLOPs and TFLOP/s of one configuration (its model, batch and
    optimizer are freed when it returns)."""
    row = _measure_step(ctx, stage, batch, precision, backend)
    if ctx.device.type == "cuda":
        import torch

        torch.cuda.empty_cache()
    return row


def _measure_step(
    ctx: Context, stage: str, batch: int, precision: str, backend: str | None
) -> dict[str, Any]:
    import torch

    from bench_flops import count_flops

    model, cfg = _stage_model(ctx, stage, batch)
    model.train()
    data = _batch(ctx, model, cfg, batch)
    step = train_step(ctx, model, cfg, precision, backend)
    if ctx.device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(ctx.device)
    start = time.perf_counter()
    step(data)  # the first step compiles (torch.compile) and allocates
    first_s = time.perf_counter() - start
    flops = count_flops(lambda: step(data)) if backend is None else None
    for _ in range(ctx.plan.warmup_steps):
        step(data)
    sync(ctx.device)
    start = time.perf_counter()
    losses = [step(data) for _ in range(ctx.plan.timed_steps)]
    sync(ctx.device)
    step_s = (time.perf_counter() - start) / ctx.plan.timed_steps
    row = {"stage": stage, "batch": batch, "precision": precision, "compile": backend,
           "step_ms": 1e3 * step_s, "images_per_s": batch / step_s, "first_step_s": first_s,
           "finite": all(map(math.isfinite, losses))}  # fmt: skip
    if ctx.device.type == "cuda":
        row["peak_memory_gib"] = torch.cuda.max_memory_allocated(ctx.device) / 2**30
    if flops is not None:
        row.update(tflop_per_step=flops / 1e12, tflops=flops / step_s / 1e12)
    return row


def _with_mfu(row: dict[str, Any], peak: float | None, flops: dict) -> dict[str, Any]:
    per_step = row.get("tflop_per_step", flops.get((row["stage"], row["batch"])))
    if per_step is not None and peak:
        row["mfu"] = per_step * 1e3 / row["step_ms"] / peak
    return row


def steps(ctx: Context, record: dict[str, Any]) -> None:
    """G0 and G3 training steps at each batch in bf16, and once in fp32 (eager)."""
    peak = ctx.state.get("bf16_peak_tflops")
    rows = record.setdefault("rows", [])
    for stage in ("g0", "g3"):
        for batch, precision in [*((b, "bf16") for b in ctx.plan.batches),
                                 (ctx.plan.fp32_batch, "fp32")]:  # fmt: skip
            rows.append(_with_mfu(measure_step(ctx, stage, batch, precision), peak, {}))
    flops = {(r["stage"], r["batch"]): r["tflop_per_step"] for r in rows if "tflop_per_step" in r}
    ctx.state["step_flops"] = [[s, b, f] for (s, b), f in flops.items()]
    first = ctx.plan.batches[0]
    rates = {r["stage"]: r["images_per_s"] for r in rows
             if r["batch"] == first and r["precision"] == "bf16"}  # fmt: skip
    record["loader_reference"] = {"samples_per_s": rates, "batch": first, "precision": "bf16"}


def compiled_steps(ctx: Context, record: dict[str, Any]) -> None:
    """G0 and G3 at the largest batch in bf16 under ``torch.compile``; an error in one stage
    is recorded in its row and the other stage still runs."""
    batch, backend = ctx.plan.batches[-1], ctx.plan.compile_backend
    flops = {(s, b): f for s, b, f in ctx.state.get("step_flops", [])}
    rows = record.setdefault("rows", [])
    for stage in ("g0", "g3"):
        try:
            row = measure_step(ctx, stage, batch, "bf16", backend)
            rows.append(_with_mfu(row, ctx.state.get("bf16_peak_tflops"), flops))
        except Exception as exc:  # a compiler error in one stage must not hide the other
            rows.append({"stage": stage, "batch": batch, "precision": "bf16", "compile": backend,
                         "error": f"{type(exc).__name__}: {exc}".splitlines()[0]})  # fmt: skip
        ctx.save(record)  # kept if the next stage's compilation runs past the limit
    failed = [r["stage"] for r in rows if "error" in r]
    if failed:
        raise RuntimeError(f"torch.compile failed for {', '.join(failed)} (see the rows)")


def agreement(ctx: Context, record: dict[str, Any]) -> None:
    """bf16 autocast vs fp32: every loss term and the gradient on one fixed G3 batch (train
    mode, the same random drop-path and patch-masking draws for both)."""
    import torch

    from paidvit.losses import PaidVitObjective
    from paidvit.train.runtime import AutocastForward

    batch_size = ctx.plan.batches[0]
    model, cfg = _stage_model(ctx, "g3", batch_size)
    model.train()
    data = _batch(ctx, model, cfg, batch_size)
    objective = PaidVitObjective(cfg.loss, cfg.model)
    out = {}
    for name, dtype in (("fp32", None), ("bf16", torch.bfloat16)):
        torch.manual_seed(1)
        model.zero_grad(set_to_none=True)
        loss = objective(AutocastForward(model, ctx.device, dtype), data)
        loss.total.backward()
        grad = torch.cat([p.grad.flatten() for p in model.parameters() if p.grad is not None])
        out[name] = ({k: float(v) for k, v in loss.terms.items()}, float(loss.total), grad)
    (terms32, total32, g32), (terms16, total16, g16) = out["fp32"], out["bf16"]
    record.update(total_fp32=total32, total_bf16=total16,
                  total_rel_diff=abs(total16 - total32) / max(abs(total32), 1e-12),
                  terms={k: [terms32[k], terms16[k]] for k in terms32},
                  grad_cosine=float(torch.nn.functional.cosine_similarity(g32, g16, dim=0)),
                  batch=batch_size)  # fmt: skip
    record["agrees"] = record["total_rel_diff"] < 2e-2 and record["grad_cosine"] > 0.99
