"""Test-time adaptation (``paidvit adapt``) and rotation ensembles (``--tta``) on a gap.

Usage::

    .venv/bin/python benchmarks/bench_adapt.py --checkpoint CKPT --data ROOT --out DIR
        [--images 300] [--steps 150] [--seeds 0 1 2] [--tta 4] [--boxes truth]
        [--set adapt.KEY=VALUE ...] [--write-docs]

For a base checkpoint (e.g. the lab's G3 trained on synthetic images only) and a root
with ``synthetic/validation``, ``lightbox`` and ``sunlamp``, this measures per domain
(median E_R, median e_t, score under the domain's protocol):

* **base** and **base + TTA(K)**: the checkpoint as it is, without and with the
  rotation ensemble;
* **+ adapt** and **+ adapt + TTA(K)**: for every seed, ``paidvit adapt`` on the HIL
  domain's unlabelled images (``--images`` of them, ``--steps`` steps, the base model's
  own mask boxes, the default objective and parameters), then the adapted checkpoint
  evaluated on that domain and on synthetic validation (to see what adaptation costs
  there); mean ± SD over the seeds.

Evaluation crops come from ``--boxes`` (``truth``: the oracle boxes, as the gap benchmark
``bench_gap.py`` reports; ``mask``: the model's own). Everything lands in
``DIR/`` (``base/``, ``<domain>-seed<s>/`` adaptation runs, ``eval/`` tables, ``eval-mask/``
with ``--boxes mask``) and
``DIR/adapt.json``; finished adaptations and evaluations are reused. ``--write-docs``
replaces the ``bench:adapt`` section of ``docs/benchmarks.md`` (``--section NAME``: the
``bench:NAME`` section, e.g. for a second box source or base model).
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from common import REPO_ROOT, load_average, machine_info, replace_section, set_threads

logger = logging.getLogger("benchmarks.adapt")
DOCS = REPO_ROOT / "docs" / "benchmarks.md"
VALIDATION = "synthetic/validation"
HIL = ("lightbox", "sunlamp")
METRICS = (("E_R_deg_median", "E_R median (°)", 2), ("e_t_median", "e_t median", 4),
           ("score_mean", "score", 4))  # fmt: skip


def evaluate(ckpt: Path, data: Path, out: Path, domains: list[str], tta: int, boxes: str):
    """``{domain: summary}`` of one evaluation (reused when ``out/summary.json`` exists)."""
    from paidvit.eval.evaluation import EvalOptions, evaluate_checkpoint
    from paidvit.train.validate import score_summary

    done = out / "summary.json"
    if done.is_file():
        return json.loads(done.read_text())
    options = EvalOptions(domains=domains, report=False, progress=False, boxes=[boxes], tta=tta,
                          num_workers=0)  # fmt: skip
    result = evaluate_checkpoint(ckpt, data, out, options)
    summary = {p.domain: score_summary(p) for p in result.predictions}
    done.write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def adapt_run(base: Path, data: Path, out: Path, domain: str, seed: int, args) -> Path:
    """The adapted checkpoint of one (domain, seed) (reused when finished)."""
    import torch

    from paidvit.adapt import AdaptRequest, adapt

    last = out / "checkpoints" / "last.pt"
    if last.is_file():
        record = torch.load(last, weights_only=True, map_location="cpu")["adapted"]
        if record["steps"] >= args.steps:
            return last
    overrides = [f"adapt.domain={domain}", f"adapt.images={args.images}",
                 f"adapt.steps={args.steps}", f"adapt.seed={seed}", *args.overrides]  # fmt: skip
    start = time.perf_counter()
    adapt(AdaptRequest(base, data, out, overrides, progress=False))
    logger.info("adapted %s seed %d in %.0f s", domain, seed, time.perf_counter() - start)
    return last


def _mean_sd(values: list[float]) -> tuple[float, float]:
    return statistics.fmean(values), (statistics.stdev(values) if len(values) > 1 else 0.0)


def measure(args) -> dict[str, Any]:
    out, data, base = Path(args.out), Path(args.data), Path(args.checkpoint)
    domains = [VALIDATION, *HIL]
    k = args.tta
    evals = out / ("eval" if args.boxes == "truth" else f"eval-{args.boxes}")
    rows: dict[str, dict[str, Any]] = {}
    for tta in dict.fromkeys((1, k)):
        res = evaluate(base, data, evals / f"base-tta{tta}", domains, tta, args.boxes)
        for d in domains:
            rows.setdefault(d, {})["base" if tta == 1 else f"base + TTA({k})"] = [res[d]]
    for domain in HIL:
        for seed in args.seeds:
            ckpt = adapt_run(base, data, out / f"{domain}-seed{seed}", domain, seed, args)
            for tta in dict.fromkeys((1, k)):
                name = f"{domain}-seed{seed}-tta{tta}"
                res = evaluate(ckpt, data, evals / name, [VALIDATION, domain], tta,
                               args.boxes)  # fmt: skip
                label = f"+ adapt ({domain})" + ("" if tta == 1 else f" + TTA({k})")
                for d in (VALIDATION, domain):
                    rows[d].setdefault(label, []).append(res[d])
    return rows


def markdown(rows: dict[str, dict[str, Any]], info: dict, args, seconds: float) -> str:
    extra = "".join(f"; {item}" for item in args.overrides)
    lines = [
        f"{info['date_utc']}, CPU {info['cpu']}, {info['torch_threads']} torch threads, git "
        f"{info['git']}; load average {info['load_average_start']} at the start, "
        f"{load_average()} at the end; {seconds / 60:.0f} min.",
        "",
        f"Base checkpoint `{args.checkpoint}`; data `{args.data}`; adaptation: {args.images} "
        f"images of the domain, {args.steps} steps, seeds {args.seeds}, the base model's own "
        f"mask boxes, default objective and parameters{extra}; "
        f"evaluation boxes `{args.boxes}`. Mean ± SD over the seeds where there are several.",
        "",
        "| domain | variant | " + " | ".join(m[1] for m in METRICS) + " |",
        "| --- | --- |" + " --- |" * len(METRICS),
    ]  # fmt: skip
    for domain, variants in rows.items():
        for variant, summaries in variants.items():
            cells = []
            for key, _, digits in METRICS:
                mean, sd = _mean_sd([s[key] for s in summaries])
                cells.append(
                    f"{mean:.{digits}f}" + (f" ± {sd:.{digits}f}" if len(summaries) > 1 else "")
                )
            lines.append(f"| {domain} | {variant} | " + " | ".join(cells) + " |")
    command = " ".join(["python benchmarks/bench_adapt.py", *sys.argv[1:]])
    lines += ["", f"Command: `{command}`"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--images", type=int, default=300)
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--tta", type=int, default=4)
    parser.add_argument("--boxes", default="truth", choices=("truth", "mask"))
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--write-docs", action="store_true")
    parser.add_argument(
        "--section", default="adapt", help="the bench:SECTION --write-docs replaces"
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    info = machine_info(set_threads(args.threads))
    start = time.perf_counter()
    rows = measure(args)
    text = markdown(rows, info, args, time.perf_counter() - start)
    Path(args.out, "adapt.json").write_text(json.dumps({"info": info, "rows": rows}, indent=1))
    print(text)
    if args.write_docs:
        DOCS.write_text(replace_section(DOCS.read_text(), args.section, text))


if __name__ == "__main__":
    main()
