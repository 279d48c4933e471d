"""Latency of the exported graph vs PyTorch eager, and per-stage timings of the two-pass pipeline.

Usage::

    .venv/bin/python benchmarks/bench_export.py [--settings tiny full] [--repeats 20]
        [--threads N] [--write-docs]

For each setting (``common.SETTINGS``: ``tiny`` = ViT-Ti/16 at 64 px, ``full`` =
ViT-B/16 at 224 px; both the full G3 model of ``configs/g3.yaml``, random init):

1. **Crop → pose latency** at batch 1 and 8: the graph of :mod:`paidvit.export` (model +
   recovery) in PyTorch eager (``torch.inference_mode``) and in onnxruntime (CPU
   provider, ``intra_op_num_threads`` = the torch threads, intra-op spinning off),
   timed interleaved (``common.time_interleaved``), medians after warm-up. OpenMP idle
   threads sleep (``OMP_WAIT_POLICY=PASSIVE``, set by ``common`` before torch loads), the
   counterpart of onnxruntime's spinning off.
2. **Two-pass per-stage timings** of :meth:`paidvit.inference.Predictor.predict` on a
   1920×1200 grey JPEG of the synthetic generator, no box given: decode (file → float
   grey), pass 1 (whole-image crop + forward with the mask head), mask → box, pass 2
   (tight crop + forward), recovery (float64 recovery + σ propagation); medians. The
   random-init mask head is set to call every pixel target (its output weights are
   zeroed, the bias made +20) so that pass 1 always finds a box; it computes as usual.

Results go to ``benchmarks/results/export-<timestamp>.json``; ``--write-docs`` rewrites
the ``bench:export`` section of ``docs/benchmarks.md``. ``benchmarks/run.py`` uses
:func:`latency_samples` for its onnxruntime figure.
"""

from __future__ import annotations

import common  # noqa: F401  (first: OMP_WAIT_POLICY=PASSIVE before torch loads)

# isort: split

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import timm  # noqa: F401  (before the generator's GL context: timm → triton after EGL segfaults)
import torch

from common import (
    REPO_ROOT,
    RESULTS_DIR,
    SETTINGS,
    build_stage_model,
    load_average,
    machine_info,
    replace_section,
    set_threads,
    time_interleaved,
    write_json,
)
from paidvit.export import INPUT_NAMES, PoseGraph, example_inputs, export_onnx, ort_session
from paidvit.inference import InputSpec, Predictor

DOCS = REPO_ROOT / "docs" / "benchmarks.md"
STAGES = ("decode", "pass1", "mask_to_box", "pass2", "recovery", "total")


def latency_samples(
    model: torch.nn.Module,
    onnx_path: Path,
    threads: int,
    repeats: int,
    batches: Sequence[int] = (1, 8),
    warmup: int = 3,
) -> dict[int, dict[str, list[float]]]:
    """``batch → {"torch": [ms, ...], "ort": [ms, ...]}`` of the crop → pose graph."""
    graph = PoseGraph(model).eval()
    session = ort_session(onnx_path, threads=threads, spinning=False)
    samples = {}
    for batch in batches:
        args = example_inputs(batch, int(model.img_size), seed=batch)
        feeds = {n: a.numpy() for n, a in zip(INPUT_NAMES, args, strict=True)}

        def eager(args=args):
            with torch.inference_mode():
                graph(*args)

        def ort(feeds=feeds):
            session.run(None, feeds)

        timings = time_interleaved({"torch": eager, "ort": ort}, warmup=warmup, repeats=repeats)
        samples[batch] = {k: [1e3 * s for s in t.samples_s] for k, t in timings.items()}
    return samples


def synthetic_jpeg(folder: Path) -> Path:
    """One 1920×1200 grey JPEG of the synthetic generator (its synthetic domain)."""
    from paidvit.synth import generate_dataset

    generate_dataset(
        folder / "ds",
        n_train=1,
        n_val=0,
        n_lightbox=0,
        n_sunlamp=0,
        size=(1920, 1200),
        seed=0,
        progress=False,
    )
    return next((folder / "ds" / "synthetic" / "images").glob("*.jpg"))


def two_pass_stages(
    model: torch.nn.Module, spec: InputSpec, image: Path, repeats: int, warmup: int = 2
) -> dict[str, float]:
    """Median milliseconds per stage of ``Predictor.predict(image)`` without a box."""
    with torch.no_grad():
        model.mask_head.out.weight.zero_()
        model.mask_head.out.bias.fill_(20.0)
    predictor = Predictor(model, spec)
    runs: dict[str, list[float]] = {stage: [] for stage in STAGES}
    for i in range(warmup + repeats):
        timings = predictor.predict(image).timings_ms
        if i >= warmup:
            for stage in STAGES:
                runs[stage].append(timings[stage])
    return {stage: statistics.median(v) for stage, v in runs.items()}


def measure_setting(name: str, threads: int, repeats: int, image: Path, tmp: Path) -> dict:
    """Export time, latency samples and two-pass stage medians for one setting."""
    model, cfg = build_stage_model(SETTINGS[name], "g3")
    model.eval()
    start = time.perf_counter()
    path = export_onnx(model, tmp / f"{name}.onnx")
    export_s = time.perf_counter() - start
    latency = latency_samples(model, path, threads, repeats)
    stages = two_pass_stages(model, InputSpec.from_model_config(cfg.model), image, repeats)
    backbone = f"{cfg.model.backbone.name} @ {cfg.model.backbone.img_size}"
    return {
        "setting": name,
        "backbone": backbone,
        "export_s": export_s,
        "latency_ms": latency,
        "two_pass_ms": stages,
    }


def markdown(result: dict[str, Any]) -> str:
    """The ``bench:export`` section: the machine line, the two tables, the command."""
    m = result["machine"]
    lines = [
        f"{m['date_utc']}, CPU {m['cpu']}, {m['torch_threads']} torch and onnxruntime threads "
        f"(OpenMP wait policy {m['omp_wait_policy']}), torch {m['torch']}, onnxruntime "
        f"{m['onnxruntime']}, git {m['git']}; load average (1, 5, 15 min) "
        f"{m['load_average_start']} at the start and {result['load_average_end']} at the end.",
        "",
        "| backbone | batch | PyTorch eager ms | onnxruntime ms | ORT / eager | export s |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for row in result["settings"]:
        for batch, ms in row["latency_ms"].items():
            eager, ort = statistics.median(ms["torch"]), statistics.median(ms["ort"])
            lines.append(
                f"| {row['backbone']} | {batch} | {eager:.1f} | {ort:.1f} | "
                f"{ort / eager:.2f} | {row['export_s']:.1f} |"
            )
    lines += [
        "",
        "| backbone (two-pass, 1920×1200 JPEG, ms) | " + " | ".join(STAGES) + " |",
        "| --- |" + " --- |" * len(STAGES),
    ]
    for row in result["settings"]:
        ms = row["two_pass_ms"]
        lines.append(f"| {row['backbone']} | " + " | ".join(f"{ms[s]:.1f}" for s in STAGES) + " |")
    lines += ["", f"Command: `{result['command']}`"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--settings", nargs="+", default=["tiny", "full"], choices=SETTINGS)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--threads", type=int, default=None, help="default: available cores")
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args(argv)
    threads = set_threads(args.threads)
    machine = machine_info(threads)
    with tempfile.TemporaryDirectory(prefix="bench_export_") as tmp:
        image = synthetic_jpeg(Path(tmp))
        rows = [measure_setting(s, threads, args.repeats, image, Path(tmp)) for s in args.settings]
    result = {
        "machine": machine,
        "settings": rows,
        "repeats": args.repeats,
        "load_average_end": load_average(),
        "command": " ".join(["python", *sys.argv]),
    }
    print(markdown(result))
    print(f"results: {write_json(result, RESULTS_DIR, 'export')}")
    if args.write_docs:
        DOCS.write_text(replace_section(DOCS.read_text(), "export", markdown(result)))
        print(f"updated {DOCS}")


if __name__ == "__main__":
    main()
