"""The Markdown summary of one ``benchmarks/run.py`` run, and its place in docs/benchmarks.md.

The summary lives between ``<!-- bench:summary:start -->`` and
``<!-- bench:summary:end -->`` at the top of ``docs/benchmarks.md``; :func:`update_doc`
rewrites only that part, so the per-area sections of the document stay as written.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from common import REPO_ROOT, replace_section

DOC_PATH = REPO_ROOT / "docs" / "benchmarks.md"
SECTION = "summary"
DOC_TITLE = "# Benchmarks\n"


def format_ratio(value: float, percent: bool = False) -> str:
    """``1.23×`` (or ``12.3 %``); ``n/a`` for NaN."""
    if not math.isfinite(value):
        return "n/a"
    if percent:
        return f"{100 * value:.1f} %"
    return f"{value:.3g}×"


def _load_line(machine: Mapping[str, Any]) -> str:
    start, end = machine.get("load_average_start"), machine.get("load_average_end")
    if not start:
        return "Load average: not available on this OS."
    text = "/".join(f"{x:g}" for x in start)
    if end:
        text += " at the start, " + "/".join(f"{x:g}" for x in end) + " at the end"
    cores = machine.get("available_cores") or 1
    busiest = max(start[0], end[0] if end else 0.0)
    if busiest > cores:
        verdict = (
            f"the {cores} cores were **shared** with other work during this run (load above "
            "the core count): absolute numbers are pessimistic and noisier; the ratios compare "
            "interleaved timings, so both sides saw the same load."
        )
    else:
        verdict = "the machine was otherwise quiet (load at most the core count)."
    return f"Load average (1/5/15 min): {text}; {verdict}"


def _header(result: Mapping[str, Any]) -> list[str]:
    m, s = result["machine"], result["setting"]
    overrides = ", ".join(f"`{o}`" for o in s["overrides"])
    gpu = f", GPU {m['cuda']} (not used by these CPU benchmarks)" if m.get("cuda") else ""
    return [
        "## Summary (one run)",
        "",
        "<!-- written by benchmarks/run.py --update-docs; edits here are overwritten -->",
        f"Setting **{s['name']}**: {overrides}; batch {s['batch_size']}; "
        f"{s['warmup']} warm-up + {s['repeats']} timed rounds per comparison, the two sides "
        "interleaved round by round. A ratio is that of the two medians; in brackets the "
        "lowest and highest of the per-round ratios (how far to trust it).",
        "",
        f"Machine: {m['cpu']}, {m['available_cores']} available cores "
        f"({m['logical_cpus']} logical CPUs){gpu}; torch {m['torch']} with "
        f"**{m['torch_threads']} threads**, OpenMP wait policy {m['omp_wait_policy']} "
        f"(onnxruntime {m['onnxruntime']}: same intra-op threads, spinning off); "
        f"Python {m['python']}; {m['date_utc']}; git {m['git']}.",
        "",
        _load_line(m),
        "",
        f"Command: `{result['command']}` ({result['elapsed_s']:.0f} s).",
        "",
    ]


def _rows(result: Mapping[str, Any]) -> list[str]:
    rows = [
        "| | figure | ratio (range over rounds) | what it says | absolute numbers |",
        "| --- | --- | --- | --- | --- |",
    ]
    for letter, section in result["sections"].items():
        if section["status"] != "ok":
            error = section["error"].replace("|", "\\|").splitlines()[0]
            rows.append(f"| ({letter}) | {section['title']} | — | failed | `{error}` |")
            continue
        for fig in section["figures"]:
            percent = fig.get("percent", False)
            ratio = format_ratio(fig["ratio"], percent)
            spread = "–".join(format_ratio(fig[k], percent) for k in ("rounds_min", "rounds_max"))
            rows.append(
                f"| ({letter}) | {fig['label']} | **{ratio}** ({spread}) | {fig['meaning']} | "
                f"{fig['absolute']} |"
            )
    return rows


def render_summary(result: Mapping[str, Any]) -> str:
    """The summary section (Markdown) of one run's result dict (as written to JSON)."""
    return "\n".join([*_header(result), *_rows(result), "", *FOOTER])


FOOTER = [
    "Reproduce: `.venv/bin/python benchmarks/run.py --setting tiny --update-docs` (ViT-Ti/16 "
    "at 64×64, batch 8: a smoke run of about a minute) or `--setting full` (below); every "
    "run writes its raw timings to `benchmarks/results/<setting>-<time>.json` (git-ignored). "
    "`--only a,d` runs some sections, `--repeats`/`--warmup` change the rounds, `--threads` "
    "the thread count. The tiny setting's ratios are smoke-test numbers: its kernels are so "
    "small that fixed per-op costs dominate, and 3 rounds on shared cores are noisy.",
    "",
    "**Full setting** (`--setting full`): ViT-B/16 at 224×224, the paper's batch 24, 1 "
    "warm-up + 5 rounds, the same five sections, on the CPU. That is GPU-scale work: about "
    "0.86 TFLOP per inference forward and 2.5 / 5.2 / 7.8 TFLOP per G0 / G3 / G3 "
    "(fraction 1) training step (`torch.utils.flop_counter`), some 200 TFLOP for the whole "
    "run: one to two hours on these 2 shared cores, where the ViT-B forward achieved "
    "≈ 40 GFLOP/s; the time scales inversely with the achieved FLOP/s of (e). "
    "`--setting full --only a,d --repeats 2` (inference and ONNX only) took 6 minutes here.",
]
"""Static text under the table: how to reproduce, and what the full setting costs."""


def update_doc(markdown: str, path: Path = DOC_PATH) -> Path:
    """Replace the summary section of ``path`` (created with a title when missing)."""
    text = path.read_text() if path.is_file() else DOC_TITLE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(replace_section(text, SECTION, markdown))
    return path
