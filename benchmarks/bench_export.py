"""Latency of the exported graph vs PyTorch eager, and of the two-pass raw-image pipeline.

Usage::

    .venv/bin/python benchmarks/bench_export.py [--configs tiny g3] [--iters 30] [--threads 2]

For each config (random init; ``tiny`` = ViT-Tiny at 64 px, ``g3`` = ViT-B/16 at 224 px,
both the full G3 model):

1. **Crop → pose latency**, batch 1 and 8: the graph of :mod:`paidvit.export`
   (model + recovery) in PyTorch eager (``torch.inference_mode``) and in onnxruntime
   (CPU provider, ``intra_op_num_threads = --threads``, intra-op spinning off so idle
   ORT threads do not steal the cores PyTorch is timed on). Median and 90th percentile
   over ``--iters`` runs after 3 warm-up runs; the two engines alternate run by run, so
   background load on shared cores affects both alike.
2. **Two-pass per-stage timings** on a 1920×1200 grey JPEG of the synthetic generator:
   decode (file → float grey), pass 1 (whole-image crop + forward with the mask head),
   mask → box, pass 2 (tight crop + forward), recovery (float64 recovery + σ
   propagation), through :class:`paidvit.inference.Predictor`. The random-init mask head
   is set to call every pixel target (its output layer's weights are zeroed), so pass 1
   always finds a box; the compute is that of the real head.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from paidvit.config import load_config
from paidvit.data import ILLUM_TARGET_NAMES
from paidvit.export import INPUT_NAMES, PoseGraph, example_inputs, export_onnx, ort_session
from paidvit.inference import InputSpec, Predictor
from paidvit.models import build_model

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _stats(ms: list[float]) -> str:
    q = np.percentile(ms, [50, 90])
    return f"{q[0]:.1f} / {q[1]:.1f}"


def latency_samples(
    model, onnx_path: Path, threads: int, iters: int, batches: tuple[int, ...] = (1, 8)
) -> dict[int, dict[str, list[float]]]:
    """``batch → {"torch": [ms, …], "ort": [ms, …]}``, ``iters`` alternating runs each."""
    graph = PoseGraph(model).eval()
    session = ort_session(onnx_path, threads=threads, spinning=False)
    rows = {}
    for batch in batches:
        args = example_inputs(batch, int(model.img_size), seed=batch)
        feeds = {n: a.numpy() for n, a in zip(INPUT_NAMES, args, strict=True)}
        times: dict[str, list[float]] = defaultdict(list)
        for i in range(iters + 3):
            with torch.inference_mode():
                t0 = time.perf_counter()
                graph(*args)
                t1 = time.perf_counter()
            session.run(None, feeds)
            t2 = time.perf_counter()
            if i >= 3:
                times["torch"].append(1e3 * (t1 - t0))
                times["ort"].append(1e3 * (t2 - t1))
        rows[batch] = dict(times)
    return rows


def bench_latency(model, onnx_path: Path, threads: int, iters: int) -> dict[int, tuple[str, str]]:
    """``batch → (PyTorch "median / p90 ms", onnxruntime "median / p90 ms")``."""
    samples = latency_samples(model, onnx_path, threads, iters)
    return {b: (_stats(t["torch"]), _stats(t["ort"])) for b, t in samples.items()}


def _synthetic_jpeg(folder: Path) -> Path:
    from paidvit.synth import generate_dataset

    generate_dataset(folder / "ds", n_train=1, n_val=0, n_lightbox=0, n_sunlamp=0,
                     size=(1920, 1200), seed=0, progress=False)  # fmt: skip
    return next((folder / "ds" / "synthetic" / "images").glob("*.jpg"))


def bench_two_pass(model, spec: InputSpec, image: Path, iters: int) -> dict[str, float]:
    """Median milliseconds per stage of ``Predictor.predict(image)`` (no box given)."""
    with torch.no_grad():
        model.mask_head.out.weight.zero_()
        model.mask_head.out.bias.fill_(20.0)
    predictor = Predictor(model, spec)
    runs: dict[str, list[float]] = defaultdict(list)
    for i in range(iters + 2):
        result = predictor.predict(image)
        if i >= 2:
            for stage, ms in result.timings_ms.items():
                runs[stage].append(ms)
    return {stage: statistics.median(v) for stage, v in runs.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", default=["tiny", "g3"])
    parser.add_argument("--iters", type=int, default=30)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    tmp = Path(tempfile.mkdtemp(prefix="bench_export_"))
    image = _synthetic_jpeg(tmp)
    print(f"torch {torch.__version__}, {args.threads} threads (PyTorch and onnxruntime)\n")
    latency, stages = {}, {}
    for name in args.configs:
        cfg = load_config(CONFIGS / f"{name}.yaml")
        torch.manual_seed(0)
        model = build_model(cfg.model, len(ILLUM_TARGET_NAMES)).eval()
        t0 = time.perf_counter()
        path = export_onnx(model, tmp / f"{name}.onnx")
        label = f"{name} ({cfg.model.backbone.name} @ {cfg.model.backbone.img_size})"
        print(f"{label}: exported in {time.perf_counter() - t0:.1f} s")
        latency[label] = bench_latency(model, path, args.threads, args.iters)
        stages[label] = bench_two_pass(model, InputSpec.from_model_config(cfg.model), image,
                                       args.iters)  # fmt: skip
    print("\n| model | batch | PyTorch eager ms (median / p90) | onnxruntime ms (median / p90) |")
    print("| --- | --- | --- | --- |")
    for label, rows in latency.items():
        for batch, (pt, ort) in rows.items():
            print(f"| {label} | {batch} | {pt} | {ort} |")
    names = ("decode", "pass1", "mask_to_box", "pass2", "recovery", "total")
    print("\n| model | " + " | ".join(names) + " |")
    print("| --- |" + " --- |" * len(names))
    for label, ms in stages.items():
        print(f"| {label} | " + " | ".join(f"{ms[n]:.1f}" for n in names) + " |")


if __name__ == "__main__":
    main()
