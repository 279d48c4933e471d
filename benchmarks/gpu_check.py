"""The GPU check: one prepared command that measures paidvit on a GPU the first time one is lent.

Usage::

    make gpu-check                                   # = the line below, with --update-docs
    python benchmarks/gpu_check.py [--out DIR] [--budget-s 470] [--only a,b]
        [--work DIR] [--update-docs [--doc docs/benchmarks.md]]
    python benchmarks/gpu_check.py --smoke [--out DIR]   # the same code paths on the CPU
    python benchmarks/gpu_check.py --render RESULT.json --update-docs   # docs from a result

On one GPU, within ``--budget-s`` seconds (default 470: the whole command stays under
8 minutes), the sections of :mod:`gpu_sections` in this order:

1. ``environment``: GPU, driver, torch, CUDA, cuDNN, host cores, the card's dense bf16
   peak (a table of known cards; an unknown card is said so) and a bf16 matmul's rate;
2. ``steps``: ViT-B/16 at 224, G0 and G3 training steps (objective, backward, clipping,
   AdamW, EMA) at batch 24 and 64 in bf16 and at batch 24 in fp32: images/s, peak
   memory, FLOPs per step, achieved TFLOP/s and MFU against the dense bf16 peak;
3. ``agreement``: bf16 vs fp32 loss (every term) and gradient on one fixed batch;
4. ``synth``: ``paidvit synth`` of a fresh 1920×1200 set, with the EGL renderer it used
   (the vendor's, or the Mesa fallback) — if it cannot render, an OpenCV-drawn set takes
   its place so that the sections after it still run;
5. ``loader``: the G3 training loader's samples/s with the host's cores, for
   ``data.augment_device`` cpu and cuda;
6. ``train``: 300 G3 steps on that set: loss falls, no non-finite step, SIGKILL after a
   checkpoint, ``--resume`` to the end;
7. ``export``: ONNX export of the GPU-trained checkpoint and onnxruntime parity;
8. ``compile``: the batch-64 bf16 G0 and G3 steps under ``torch.compile``, in a child
   process (a compiler crash or hang costs only this section; an error in one stage is
   recorded and the other still runs).

Every section has a time limit (in-process sections by ``SIGALRM``, the others by their
subprocess timeouts) and the whole run a budget; a section that fails, times out or finds
no time left is recorded as such and the next one runs (a ``--budget-s`` above the
plan's stretches every section's limit by the same factor: a slow or loaded machine).
The JSON result (``<out>/gpu-check-<UTC time>.json``, default ``benchmarks/results/``)
is rewritten after every section, so an interrupted run keeps what it measured;
``--update-docs`` writes the ``bench:gpu-check`` section of ``docs/benchmarks.md``.
Pretrained weights are never downloaded (random init). ``--smoke``: ViT-Ti at 32 px,
tiny batches and sets, a few steps, ``torch.compile(backend="eager")``, on the CPU — a
minute; the test suite runs it with a 4× budget, so that a loaded machine does not make
it time out.
"""

from __future__ import annotations

import common  # noqa: F401  (first: OMP_WAIT_POLICY=PASSIVE before torch loads)

# isort: split

import argparse
import dataclasses
import json
import logging
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from common import REPO_ROOT, RESULTS_DIR, git_revision, load_average, replace_section
from gpu_report import render_markdown
from gpu_sections import SECTIONS, Context, Plan, Section, SectionTimeout, time_limit
from paidvit.files import write_json, write_text

logger = logging.getLogger("gpu_check")
DOC_PATH = REPO_ROOT / "docs" / "benchmarks.md"
DOC_SECTION = "gpu-check"
RESERVE_S = 5.0
"""Seconds of the budget kept for writing the result and the docs."""


def _in_child(ctx: Context, section: Section, limit_s: float, record: dict[str, Any]) -> None:
    """Run ``section`` in a child process (its own CUDA context and compiler state)."""
    state = ctx.work / f"{section.name}-state.json"
    out = ctx.work / f"{section.name}-result.json"
    write_json(state, ctx.to_dict(), indent=None)
    cmd = [sys.executable, __file__, "--child", section.name, "--state", str(state)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=limit_s, check=False)
    except subprocess.TimeoutExpired:
        proc = None
    if out.is_file():  # what the child saved, also when it was stopped
        record.update(json.loads(out.read_text()))
    if proc is None:
        raise SectionTimeout(f"child process ran past {limit_s:.0f} s")
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"child process exited with {proc.returncode}: {tail[0]}")


def run_section(ctx: Context, section: Section, limit_s: float) -> dict[str, Any]:
    """One section under its time limit → ``{"status", "elapsed_s", "limit_s", ...}``."""
    record: dict[str, Any] = {}
    start = time.perf_counter()
    ctx.deadline = time.monotonic() + limit_s
    try:
        if section.child:
            _in_child(ctx, section, limit_s, record)
        else:
            with time_limit(limit_s):
                section.fn(ctx, record)
        status: dict[str, Any] = {"status": "ok"}
    except SectionTimeout as exc:
        status = {"status": "timeout", "error": str(exc)}
    except Exception as exc:  # a broken section must not hide the others' numbers
        status = {"status": "error", "error": f"{type(exc).__name__}: {exc}".splitlines()[0],
                  "traceback": traceback.format_exc()}  # fmt: skip
    elapsed = time.perf_counter() - start
    logger.info("%s: %s in %.1f s", section.name, status["status"], elapsed)
    return {**status, "elapsed_s": round(elapsed, 2), "limit_s": round(limit_s, 1), **record}


def _skip_reason(ctx: Context, section: Section, remaining_s: float) -> str | None:
    missing = [key for key in section.needs if key not in ctx.state]
    if missing:
        return f"needs {', '.join(missing)} from an earlier section"
    if remaining_s < section.min_s:
        return f"no time left ({remaining_s:.0f} s of the budget, needs ≥ {section.min_s:.0f} s)"
    return None


def run_check(
    ctx: Context, names: list[str], budget_s: float, save: Callable[[dict], None]
) -> dict[str, Any]:
    """Every named section in order within ``budget_s``; ``save`` gets the result after each.

    A budget above the plan's stretches every section's limit by the same factor.
    """
    deadline = time.monotonic() + budget_s
    stretch = max(1.0, budget_s / ctx.plan.budget_s)
    result: dict[str, Any] = {"smoke": ctx.plan.smoke, "plan": dataclasses.asdict(ctx.plan),
                              "budget_s": budget_s, "git": git_revision(),
                              "load_average_start": load_average(), "sections": {}}  # fmt: skip
    for name in names:
        section = SECTIONS[name]
        remaining = deadline - time.monotonic() - RESERVE_S
        reason = _skip_reason(ctx, section, remaining)
        if reason is not None:
            logger.warning("%s: skipped (%s)", name, reason)
            result["sections"][name] = {"status": "skipped", "error": reason}
        else:
            limit = min(ctx.plan.limit(name) * stretch, remaining)
            logger.info("%s (limit %.0f s) ...", name, limit)
            result["sections"][name] = run_section(ctx, section, limit)
        result["elapsed_s"] = round(budget_s - (deadline - time.monotonic()), 1)
        result["load_average_end"] = load_average()
        save(result)
    return result


def _child_main(name: str, state_path: Path) -> int:
    """``--child NAME``: run one section in this process, its record beside the state."""
    ctx = Context.from_dict(json.loads(state_path.read_text()))
    out = ctx.work / f"{name}-result.json"
    ctx.flush = lambda record: write_json(out, record, indent=None, default=str)
    record: dict[str, Any] = {}
    try:
        SECTIONS[name].fn(ctx, record)
    finally:
        ctx.save(record)
    return 0


def _parse_only(text: str | None) -> list[str]:
    names = list(SECTIONS) if not text else [x.strip() for x in text.split(",") if x.strip()]
    unknown = sorted(set(names) - set(SECTIONS))
    if unknown:
        raise SystemExit(f"gpu_check.py: error: --only: unknown {unknown}; choose from "
                         f"{list(SECTIONS)}")  # fmt: skip
    return names


def _cuda_available() -> bool:
    import torch

    return torch.cuda.is_available()


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--smoke", action="store_true", help="tiny model and sets, on the CPU")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="folder for the JSON")
    parser.add_argument("--work", type=Path, default=None, help="folder for data and runs")
    parser.add_argument("--budget-s", type=float, default=None, help="seconds for everything")
    parser.add_argument("--only", default=None, help="comma-separated sections")
    parser.add_argument("--update-docs", action="store_true", help="rewrite the docs section")
    parser.add_argument("--doc", type=Path, default=DOC_PATH, help="document to update")
    parser.add_argument("--render", type=Path, default=None, help="docs from this result JSON")
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--state", type=Path, default=None, help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def _update_docs(result: dict[str, Any], doc: Path) -> None:
    write_text(doc, replace_section(doc.read_text(), DOC_SECTION, render_markdown(result)))
    print(f"updated: {doc}")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    if args.child:
        return _child_main(args.child, args.state)
    if args.render:
        result = json.loads(args.render.read_text())
        print(render_markdown(result))
        if args.update_docs:
            _update_docs(result, args.doc)
        return 0
    names = _parse_only(args.only)
    if not args.smoke and not _cuda_available():
        print("gpu_check.py: error: no CUDA device; run `python benchmarks/gpu_check.py "
              "--smoke` on a CPU", file=sys.stderr)  # fmt: skip
        return 2
    plan = Plan.smoke_plan() if args.smoke else Plan.full_plan()
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"gpu-check-{'smoke-' if plan.smoke else ''}{stamp}.json"
    with Context.create(plan, args.work) as ctx:

        def save(result: dict[str, Any]) -> None:
            write_json(path, result, default=str)

        result = run_check(ctx, names, args.budget_s or plan.budget_s, save)
    print(render_markdown(result))
    print(f"\nresult: {path}")
    if args.update_docs:
        _update_docs(result, args.doc)
    failed = [n for n, s in result["sections"].items() if s["status"] != "ok"]
    if failed:
        print(f"not ok: {', '.join(failed)} (see the JSON)", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
