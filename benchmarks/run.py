"""The benchmark entry point: every speed figure of paidvit as a ratio measured in one run.

Usage::

    .venv/bin/python benchmarks/run.py --setting tiny|full [--out benchmarks/results/]
        [--threads N] [--only a,b,...] [--update-docs]

Figures (each a ratio of two sides timed in this process, interleaved, medians after
warm-up — see ``common`` — with the absolute numbers beside it):

(a) PAID-ViT inference path vs bare timm ``forward_features`` (same backbone, batch);
(b) a G3 training step (paired + rotated views) vs a G0 step;
(c) loader samples/s per worker vs model training images/s (workers needed to keep up);
(d) onnxruntime vs PyTorch eager on the exported crop → pose graph (ORT spinning off);
(e) achieved model FLOP/s vs a dense float32 matmul peak (same threads).

The measurements are the per-area scripts' own functions (``bench_model``,
``bench_data``, ``bench_train``, ``bench_export``, ``bench_flops``); this file only
chooses their arguments from the setting, collects the figures, and writes
``<out>/<setting>-<timestamp>.json`` and, with ``--update-docs``, the summary section
of ``docs/benchmarks.md`` (between its ``bench:summary`` markers, nothing else).
Settings: ``tiny`` — ViT-Ti/16 at 64×64, batch 8, a smoke run of about a minute;
``full`` — ViT-B/16 at 224, the paper's batch 24.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import statistics
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common import (
    REPO_ROOT,
    RESULTS_DIR,
    SETTINGS,
    Setting,
    build_stage_model,
    load_average,
    machine_info,
    set_threads,
    write_json,
)
from summary import DOC_PATH, render_summary, update_doc

logger = logging.getLogger("benchmarks")


@dataclass(frozen=True)
class Figure:
    """One line of the summary: a ratio, what it means, and the absolute numbers behind it."""

    label: str
    ratio: float
    meaning: str
    absolute: str
    percent: bool = False
    """Show the ratio as a percentage (fractions of a peak) rather than as ``×``."""

    def to_dict(self) -> dict[str, Any]:
        return vars(self).copy()


SectionFn = Callable[[Setting, int], tuple[list[Figure], dict[str, Any]]]
"""``(setting, threads) → (figures, raw results)``."""


def _ms(row: dict[str, Any]) -> str:
    return f"{1e3 * row['median_s']:.1f} ms"


def _section_inference(setting: Setting, threads: int) -> tuple[list[Figure], dict[str, Any]]:
    from bench_model import measure_inference

    raw = measure_inference(setting)
    bare, paid = raw["inference"]["bare_forward_features"], raw["inference"]["paidvit_inference"]
    figure = Figure(
        label="PAID-ViT inference path (G3, eval) / bare timm forward_features",
        ratio=1 + raw["inference_overhead"],
        meaning="time of the whole crop → pose forward relative to the backbone alone "
        "(same backbone instance and batch; goal ≤ 1.05×)",
        absolute=f"{_ms(paid)} vs {_ms(bare)} per batch of {setting.batch_size}; FLOPs "
        f"{1 + raw['inference_overhead_flops']:.3f}×",
    )
    return [figure], raw


def _section_train_step(setting: Setting, threads: int) -> tuple[list[Figure], dict[str, Any]]:
    from bench_model import measure_training

    raw = measure_training(setting)
    rows = raw["training"]
    g0 = rows["g0_step"]
    figures = [
        Figure(
            label=f"G3 training step (consistency fraction {fraction}) / G0 step",
            ratio=raw[key],
            meaning="optimizer step (objective, backward, AdamW) of the full model with "
            "plain + strong + rotated views vs the FastPose-style baseline"
            + (" (goal ≤ 2.2×)" if fraction == "0.5" else " (every sample's extra views)"),
            absolute=f"{_ms(rows[row])} vs {_ms(g0)} per step of {setting.batch_size} images; "
            f"FLOPs {raw[key + '_flops']:.2f}×",
        )
        for fraction, row, key in (
            ("0.5", "g3_step", "g3_over_g0"),
            ("1.0", "g3_step_fraction_1", "g3_f1_over_g0"),
        )
    ]
    return figures, raw


def _section_onnx(setting: Setting, threads: int) -> tuple[list[Figure], dict[str, Any]]:
    from bench_export import latency_samples
    from paidvit.export import export_onnx

    model = build_stage_model(setting, "g3")[0].eval()
    with tempfile.TemporaryDirectory(prefix="bench_onnx_") as tmp:
        path = export_onnx(model, Path(tmp) / "g3.onnx")
        batches = tuple(dict.fromkeys((1, setting.batch_size)))
        samples = latency_samples(model, path, threads, setting.repeats, batches)
    figures = []
    for batch, ms in samples.items():
        eager, ort = statistics.median(ms["torch"]), statistics.median(ms["ort"])
        figures.append(
            Figure(
                label=f"onnxruntime / PyTorch eager, batch {batch}",
                ratio=ort / eager,
                meaning="latency of the exported crop → pose graph (G3, recovery inside) in "
                f"onnxruntime ({threads} intra-op threads, spinning off) vs eager "
                "(inference_mode); < 1 means onnxruntime is faster",
                absolute=f"{ort:.1f} ms vs {eager:.1f} ms per call",
            )
        )
    return figures, {"latency_ms": {str(b): ms for b, ms in samples.items()}}


def _section_flops(setting: Setting, threads: int) -> tuple[list[Figure], dict[str, Any]]:
    from bench_flops import count_flops, measure_flops
    from bench_model import train_step_workload

    step = train_step_workload(setting, "g3")
    raw = measure_flops(setting, {"g3_training_step": (step, count_flops(step))})
    peak = raw["matmul"]
    figures = [
        Figure(
            label=f"{name.replace('_', ' ')} / matmul peak",
            ratio=row["fraction_of_peak"],
            meaning="fraction of the float32 matmul peak achieved (FLOPs counted by "
            "torch.utils.flop_counter)",
            absolute=f"{row['gflop_per_s']:.1f} vs {peak['gflop_per_s']:.1f} GFLOP/s "
            f"({row['flops'] / 1e9:.2f} GFLOP per call; matmul n={peak['n']})",
            percent=True,
        )
        for name, row in raw["workloads"].items()
    ]
    return figures, raw


SECTIONS: dict[str, tuple[str, SectionFn]] = {
    "a": ("PAID-ViT inference path vs bare timm forward_features", _section_inference),
    "b": ("G3 vs G0 training step", _section_train_step),
    "d": ("onnxruntime vs PyTorch eager", _section_onnx),
    "e": ("achieved model FLOP/s vs matmul peak", _section_flops),
}
"""Letter → (title, measurement), in the order of the issue's list."""


def run_sections(setting: Setting, threads: int, letters: list[str]) -> dict[str, Any]:
    """Run the chosen sections; a failing one is recorded with its error, the rest go on."""
    results: dict[str, Any] = {}
    for letter in letters:
        title, fn = SECTIONS[letter]
        logger.info("(%s) %s ...", letter, title)
        start = time.perf_counter()
        entry: dict[str, Any] = {"title": title}
        try:
            figures, raw = fn(setting, threads)
            entry.update(status="ok", figures=[f.to_dict() for f in figures], raw=raw)
        except Exception as exc:  # a broken section must not hide the others' numbers
            logger.error("(%s) failed: %s", letter, exc)
            entry.update(
                status="error",
                error=f"{type(exc).__name__}: {exc}",
                traceback=traceback.format_exc(),
            )
        entry["elapsed_s"] = time.perf_counter() - start
        results[letter] = entry
    return results


def _parse_only(text: str | None) -> list[str]:
    if not text:
        return list(SECTIONS)
    letters = [x.strip() for x in text.split(",") if x.strip()]
    unknown = sorted(set(letters) - set(SECTIONS))
    if unknown:
        raise SystemExit(
            f"run.py: error: --only: unknown section(s) {unknown}; choose from {list(SECTIONS)}"
        )
    return letters


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--setting", choices=sorted(SETTINGS), default="tiny")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="folder for the JSON")
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch and onnxruntime intra-op threads (default: available cores)",
    )
    parser.add_argument("--only", default=None, help="comma-separated sections, e.g. a,e")
    parser.add_argument(
        "--update-docs", action="store_true", help="rewrite the summary section of --doc"
    )
    parser.add_argument(
        "--doc",
        type=Path,
        default=DOC_PATH,
        help=f"document to update (default {DOC_PATH.relative_to(REPO_ROOT)})",
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    letters = _parse_only(args.only)
    setting = SETTINGS[args.setting]
    threads = set_threads(args.threads)
    command = "python benchmarks/run.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    result: dict[str, Any] = {
        "command": command.strip(),
        "setting": setting.to_dict(),
        "machine": machine_info(threads),
    }
    start = time.perf_counter()
    result["sections"] = run_sections(setting, threads, letters)
    result["elapsed_s"] = time.perf_counter() - start
    result["machine"]["load_average_end"] = load_average()
    path = write_json(result, args.out, setting.name)
    markdown = render_summary(result)
    print(markdown)
    print(f"\nresults: {path}")
    if args.update_docs:
        print(f"updated: {update_doc(markdown, args.doc)}")
    failed = [k for k, v in result["sections"].items() if v["status"] != "ok"]
    if failed:
        print(f"failed sections: {', '.join(failed)} (see the JSON)", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
