"""The benchmark entry point: every speed figure of paidvit as a ratio measured in one run.

Usage::

    .venv/bin/python benchmarks/run.py --setting tiny|full [--out benchmarks/results/]
        [--threads N] [--only a,b,...] [--repeats R] [--warmup W] [--data DIR]
        [--update-docs [--doc docs/benchmarks.md]]

Figures (each a ratio of two sides timed in this process, interleaved, medians after
warm-up — see ``common`` — with the absolute numbers beside it):

(a) PAID-ViT inference path vs bare timm ``forward_features`` (same backbone, batch);
(b) a G3 training step (paired + rotated views) vs a G0 step;
(c) loader samples/s per worker vs model training images/s (workers needed to keep up);
(d) onnxruntime vs PyTorch eager on the exported crop → pose graph (ORT spinning off);
(e) achieved model FLOP/s vs a dense float32 matmul peak (same threads).

The measurements are the per-area scripts' own functions (``bench_model``,
``bench_data``, ``bench_export``, ``bench_flops``; see ``sections``); this file only
picks the setting, runs the sections, and writes ``<out>/<setting>-<timestamp>.json``
and, with ``--update-docs``, the summary section of ``docs/benchmarks.md`` (between its
``bench:summary`` markers, nothing else). ``bench_train.py`` (the whole training loop
per variant) and ``bench_synth.py`` (the generator) run on their own.
Settings: ``tiny`` — ViT-Ti/16 at 64×64, batch 8, a smoke run of about a minute;
``full`` — ViT-B/16 at 224, the paper's batch 24 (GPU-class work: see docs/benchmarks.md).
Exit status 1 when a section failed (its error is in the JSON and the summary).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import shlex
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from common import (
    REPO_ROOT,
    RESULTS_DIR,
    SETTINGS,
    load_average,
    machine_info,
    set_threads,
    write_json,
)
from sections import SECTIONS, Context
from summary import DOC_PATH, render_summary, update_doc

logger = logging.getLogger("benchmarks")


def run_sections(ctx: Context, letters: list[str]) -> dict[str, Any]:
    """Run the chosen sections; a failing one is recorded with its error, the rest go on."""
    results: dict[str, Any] = {}
    for letter in letters:
        title, fn = SECTIONS[letter]
        logger.info("(%s) %s ...", letter, title)
        start = time.perf_counter()
        entry: dict[str, Any] = {"title": title}
        try:
            figures, raw = fn(ctx)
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
        "--data",
        type=Path,
        default=None,
        help="SPEED+ root for (c), kept and reused (default: a temporary folder per run)",
    )
    parser.add_argument("--repeats", type=int, default=None, help="timed rounds (overrides)")
    parser.add_argument("--warmup", type=int, default=None, help="warm-up rounds (overrides)")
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
    changes = {"repeats": args.repeats, "warmup": args.warmup}
    setting = dataclasses.replace(setting, **{k: v for k, v in changes.items() if v is not None})
    threads = set_threads(args.threads)
    command = "python benchmarks/run.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    result: dict[str, Any] = {
        "command": command.strip(),
        "setting": setting.to_dict(),
        "machine": machine_info(threads),
    }
    start = time.perf_counter()
    result["sections"] = run_sections(Context(setting, threads, args.data), letters)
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
