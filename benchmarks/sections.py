"""The five figures of ``benchmarks/run.py``, each from the per-area scripts' own functions.

A section takes a :class:`Context` and returns ``(figures, raw)``: the summary lines
(:class:`Figure`: a ratio, what it says, the absolute numbers behind it) and the raw
measurements for the JSON. Nothing here times anything itself except (c), which
interleaves two workloads of other scripts (``bench_data`` and ``bench_model``).
"""

from __future__ import annotations

import logging
import statistics
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common import Setting, build_stage_model, round_ratios, time_interleaved

logger = logging.getLogger("benchmarks")


@dataclass(frozen=True)
class Figure:
    """One line of the summary: a ratio, what it means, and the absolute numbers behind it."""

    label: str
    ratio: float
    meaning: str
    absolute: str
    rounds: list[float]
    """The same ratio in each interleaved round (see :func:`common.round_ratios`)."""
    percent: bool = False
    """Show the ratio as a percentage (fractions of a peak) rather than as ``×``."""

    def to_dict(self) -> dict[str, Any]:
        return {**vars(self), "rounds_min": min(self.rounds), "rounds_max": max(self.rounds)}


@dataclass(frozen=True)
class Context:
    """What every section gets: the setting, torch's thread count, the loader's images."""

    setting: Setting
    threads: int
    data_dir: Path | None = None
    """SPEED+-layout root for (c), generated there when short of images; None = a
    temporary folder for this run."""


Section = tuple[list[Figure], dict[str, Any]]


def _ms(row: dict[str, Any]) -> str:
    return f"{1e3 * row['median_s']:.1f} ms"


def inference(ctx: Context) -> Section:
    """(a) PAID-ViT inference path vs bare timm ``forward_features`` (``bench_model``)."""
    from bench_model import measure_inference

    raw = measure_inference(ctx.setting)
    bare, paid = raw["inference"]["bare_forward_features"], raw["inference"]["paidvit_inference"]
    figure = Figure(
        label="PAID-ViT inference path (G3, eval) / bare timm forward_features",
        ratio=1 + raw["inference_overhead"],
        meaning="time of the whole crop → pose forward relative to the backbone alone "
        "(same backbone instance and batch; goal ≤ 1.05×)",
        absolute=f"{_ms(paid)} vs {_ms(bare)} per batch of {ctx.setting.batch_size}; process "
        f"CPU time {1 + raw['inference_overhead_cpu']:.3f}×, FLOPs "
        f"{1 + raw['inference_overhead_flops']:.3f}×",
        rounds=round_ratios(paid["samples_s"], bare["samples_s"]),
    )
    return [figure], raw


def train_step(ctx: Context) -> Section:
    """(b) G3 training steps vs a G0 step (``bench_model``)."""
    from bench_model import measure_training

    raw = measure_training(ctx.setting)
    rows = raw["training"]
    figures = [
        Figure(
            label=f"G3 training step (consistency fraction {fraction}) / G0 step",
            ratio=raw[key],
            meaning="optimizer step (objective, backward, AdamW) of the full model with "
            "plain + rotated views and the weak teacher vs the FastPose-style baseline"
            + (" (goal ≤ 2.2×)" if fraction == "0.5" else " (every sample's extra views)"),
            absolute=f"{_ms(rows[row])} vs {_ms(rows['g0_step'])} per step of "
            f"{ctx.setting.batch_size} images; process CPU time {raw[key + '_cpu']:.2f}×, "
            f"FLOPs {raw[key + '_flops']:.2f}×",
            rounds=round_ratios(rows[row]["samples_s"], rows["g0_step"]["samples_s"]),
        )
        for fraction, row, key in (
            ("0.5", "g3_step", "g3_over_g0"),
            ("1.0", "g3_step_fraction_1", "g3_f1_over_g0"),
        )
    ]
    return figures, raw


@contextmanager
def _loader_root(ctx: Context) -> Iterator[Path]:
    """The SPEED+ root of (c): ``ctx.data_dir``, or a temporary folder removed afterwards."""
    from bench_data import ensure_data

    if ctx.data_dir is not None:
        ensure_data(ctx.data_dir, ctx.setting.loader_samples)
        yield ctx.data_dir
        return
    with tempfile.TemporaryDirectory(prefix="bench_loader_") as tmp:
        root = Path(tmp) / "speedplus"
        ensure_data(root, ctx.setting.loader_samples)
        yield root


def _one_thread(fn: Callable[[], None], threads: int) -> Callable[[], None]:
    """``fn`` run as a DataLoader worker runs it (one torch thread), then ``threads`` again."""
    import torch

    def run() -> None:
        torch.set_num_threads(1)
        try:
            fn()
        finally:
            torch.set_num_threads(threads)

    return run


def _loader_figures(ctx: Context, model_rate: float, timings: dict, cpu: dict, n: int) -> list:
    """The three figures of (c) from the interleaved timings of the model and both loaders."""
    from bench_data import gpu_rates

    setting = ctx.setting
    before, after = timings["before"].rate(n), timings["after"].rate(n)
    rates, source = gpu_rates(None)
    gpu_rate = rates["g3"]
    per_cpu_s = {k: n / statistics.median(v[setting.warmup :]) for k, v in cpu.items()}
    return [
        Figure(
            label="G3 model training images/s ÷ G3 loader samples/s per worker",
            ratio=model_rate / before,
            meaning="DataLoader workers needed to keep this machine's training step fed (≤ 1: "
            "one worker keeps up; a CPU run augments in the workers, `data.augment_device: "
            "auto`)",
            absolute=f"model {model_rate:.1f} images/s ({ctx.threads} threads, batch "
            f"{setting.batch_size}) vs loader {before:.1f} samples/s per worker, "
            f"{per_cpu_s['before']:.1f} per CPU-second (1 thread; 1920×1200 JPEGs, plain + "
            f"weak + rotated views, FPM, {ctx.setting.name} input, {n} images a round)",
            rounds=round_ratios(
                timings["before"].samples_s, timings["model"].samples_s, setting.batch_size / n
            ),
        ),
        Figure(
            label="G3 loader CPU side per worker, after ÷ before the device augmentation",
            ratio=per_cpu_s["after"] / per_cpu_s["before"],
            meaning="samples per CPU-second of one worker when it only decodes the crop's "
            "region, warps, reads the mask and thumbnail indexes and draws the augmentation "
            "(for the GPU), vs augmenting itself, decoding whole JPEGs, PNG masks and the "
            "FPM partner's JPEG",
            absolute=f"{per_cpu_s['after']:.1f} vs {per_cpu_s['before']:.1f} samples per "
            f"CPU-second ({after:.1f} vs {before:.1f} per wall-second)",
            rounds=round_ratios(cpu["before"][setting.warmup :], cpu["after"][setting.warmup :]),
        ),
        Figure(
            label="workers needed per GPU: GPU G3 samples/s ÷ loader samples/s per worker",
            ratio=gpu_rate / per_cpu_s["after"],
            meaning=f"ViT-B/16 at 224, G3 at {gpu_rate:.0f} samples/s, {source}; the CPU side "
            "of one worker after the change, per CPU-second, at this setting's input size",
            absolute=f"{gpu_rate:.0f} vs {per_cpu_s['after']:.1f} samples/s",
            rounds=[gpu_rate * s / n for s in cpu["after"][setting.warmup :]],
        ),
    ]


def loader(ctx: Context) -> Section:
    """(c) G3 loader per worker (before/after the device augmentation) vs the training step."""
    import cv2

    from bench_data import EpochRunner, dataset
    from bench_model import train_step_workload

    setting = ctx.setting
    model = build_stage_model(setting, "g3")[0]
    step = train_step_workload(setting, "g3")
    cv2.setNumThreads(1)  # as in a worker (paidvit.data.loader); nothing else here uses cv2
    with _loader_root(ctx) as root:
        size = {"img": model.img_size, "patch": model.patch_size}
        runners = {
            when: EpochRunner(
                dataset(root, "g3", None, when == "after", **size), setting.batch_size
            )
            for when in ("before", "after")
        }
        n = len(runners["before"].ds)
        fns = {k: _one_thread(r, ctx.threads) for k, r in runners.items()} | {"model": step}
        timings = time_interleaved(fns, warmup=setting.warmup, repeats=setting.repeats)
    model_rate = timings["model"].rate(setting.batch_size)
    cpu = {k: r.cpu_s for k, r in runners.items()}
    figures = _loader_figures(ctx, model_rate, timings, cpu, n)
    raw = {
        "model_images_per_s": model_rate,
        "loader_samples_per_cpu_s": {
            k: n / statistics.median(v[setting.warmup :]) for k, v in cpu.items()
        },  # fmt: skip
        "images": n,
        "timings": {name: t.to_dict() for name, t in timings.items()},
    }
    return figures, raw


def onnx(ctx: Context) -> Section:
    """(d) onnxruntime vs PyTorch eager on the exported graph (``bench_export``)."""
    from bench_export import latency_samples
    from paidvit.export import export_onnx

    model = build_stage_model(ctx.setting, "g3")[0].eval()
    with tempfile.TemporaryDirectory(prefix="bench_onnx_") as tmp:
        path = export_onnx(model, Path(tmp) / "g3.onnx")
        batches = tuple(dict.fromkeys((1, ctx.setting.batch_size)))
        samples = latency_samples(
            model, path, ctx.threads, ctx.setting.repeats, batches, warmup=ctx.setting.warmup
        )
    figures = []
    for batch, ms in samples.items():
        eager, ort = statistics.median(ms["torch"]), statistics.median(ms["ort"])
        figures.append(
            Figure(
                label=f"onnxruntime / PyTorch eager, batch {batch}",
                ratio=ort / eager,
                meaning="latency of the exported crop → pose graph (G3, recovery inside) in "
                f"onnxruntime ({ctx.threads} intra-op threads, spinning off) vs eager "
                "(inference_mode); < 1 means onnxruntime is faster",
                absolute=f"{ort:.1f} ms vs {eager:.1f} ms per call",
                rounds=round_ratios(ms["ort"], ms["torch"]),
            )
        )
    return figures, {"latency_ms": {str(b): ms for b, ms in samples.items()}}


def flops(ctx: Context) -> Section:
    """(e) achieved FLOP/s of the inference forward and a G3 step vs the matmul peak."""
    from bench_flops import count_flops, measure_flops
    from bench_model import train_step_workload

    step = train_step_workload(ctx.setting, "g3")
    raw = measure_flops(ctx.setting, {"g3_training_step": (step, count_flops(step))})
    peak = raw["matmul"]
    figures = [
        Figure(
            label=f"{name.replace('_', ' ')} / matmul peak",
            ratio=row["fraction_of_peak"],
            meaning="fraction of the float32 matmul peak achieved (FLOPs counted by "
            "torch.utils.flop_counter)",
            absolute=f"{row['gflop_per_s']:.1f} vs {peak['gflop_per_s']:.1f} GFLOP/s "
            f"({row['flops'] / 1e9:.2f} GFLOP per call; matmul n={peak['n']})",
            rounds=round_ratios(peak["samples_s"], row["samples_s"], row["flops"] / peak["flops"]),
            percent=True,
        )
        for name, row in raw["workloads"].items()
    ]
    return figures, raw


SECTIONS: dict[str, tuple[str, Callable[[Context], Section]]] = {
    "a": ("PAID-ViT inference path vs bare timm forward_features", inference),
    "b": ("G3 vs G0 training step", train_step),
    "c": ("loader samples/s per worker vs model training images/s", loader),
    "d": ("onnxruntime vs PyTorch eager", onnx),
    "e": ("achieved model FLOP/s vs matmul peak", flops),
}
"""Letter → (title, measurement), in the order of the issue's list."""
