"""End-to-end training throughput of ``paidvit.train.train`` per variant (images/s, memory).

Usage::

    .venv/bin/python benchmarks/bench_train.py [--setting tiny|full] [--variants g0 g1 g2 g3]
        [--data ROOT] [--steps N] [--warmup W] [--workers K] [--threads T] [--write-docs]

For each variant (``configs/<variant>.yaml`` at the setting's backbone, input size and
batch, see ``common.SETTINGS``) this runs the real training loop — data loading and
augmentation, the objective on every view the variant uses, backward, clipping, the
per-step all-reduce, AdamW, EMA, logging — for ``W + N`` optimizer steps into a
temporary run folder, and reads the per-step timestamps of ``metrics.jsonl``
(``train.log_every_steps=1``). Reported:

* ``images_per_s``: batch / median step time over the ``N`` timed steps (steady state;
  a step that happens to hold an epoch-end checkpoint does not move the median);
* ``images_per_s_mean``: ``N × batch`` / the wall time of those steps (everything in);
* ``peak_gpu_gib``: ``torch.cuda.max_memory_allocated`` of the run (GPU only).

"Images" are plain-view images (the batch size); G3 also runs its strong and rotated
views on ``loss.consistency_fraction`` of them. Without ``--data`` a small synthetic
SPEED+ root is generated first (:func:`paidvit.synth.generate_dataset`, 320×200) in a
temporary folder. On a GPU the precision is the config's ``auto`` (bf16 autocast).
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

import torch

from common import (
    REPO_ROOT,
    RESULTS_DIR,
    SETTINGS,
    Setting,
    machine_info,
    replace_section,
    set_threads,
    stage_config,
    write_json,
)

logger = logging.getLogger("bench_train")
DOCS = REPO_ROOT / "docs" / "benchmarks.md"
VARIANTS = ("g0", "g1", "g2", "g3")


def synthetic_root(out: Path, n_train: int) -> Path:
    """A small SPEED+-layout root at 320×200 (train ``n_train``, validation 8)."""
    import paidvit.train.loop  # noqa: F401 (timm/triton before the EGL context; see tests)
    from paidvit.synth import generate_dataset

    generate_dataset(
        out, n_train=n_train, n_val=8, n_lightbox=0, n_sunlamp=0, size=(320, 200),
        seed=0, workers=1, progress=False,
    )  # fmt: skip
    return out


def _step_times(metrics: Path) -> list[float]:
    """Seconds between consecutive ``train`` records (one per optimizer step)."""
    stamps = [
        r["time"]
        for r in map(json.loads, metrics.read_text().splitlines())
        if r["event"] == "train"
    ]
    return [b - a for a, b in zip(stamps, stamps[1:], strict=False)]


def measure_variant(
    setting: Setting, variant: str, root: Path, steps: int, warmup: int, workers: int
) -> dict[str, Any]:
    """Train ``warmup + steps`` updates of ``variant``; the throughput of the last ``steps``."""
    from paidvit.train import train

    cfg = stage_config(
        setting, variant, f"train.max_steps={warmup + steps + 1}", "train.epochs=100000",
        "train.log_every_steps=1", "train.ckpt_every_steps=1000000000",
        "train.val_every_epochs=1000000", "eval.domains=[validation]",
        f"data.num_workers={workers}",
    )  # fmt: skip
    cfg.data.root = str(root)
    cuda = torch.cuda.is_available()
    if cuda:
        torch.cuda.reset_peak_memory_stats()
    with tempfile.TemporaryDirectory(prefix=f"bench-train-{variant}-") as tmp:
        train(cfg, Path(tmp) / "run")
        dts = _step_times(Path(tmp) / "run" / "metrics.jsonl")[warmup:]
    batch = cfg.train.batch_size
    return {
        "variant": variant,
        "batch_size": batch,
        "img_size": cfg.model.backbone.img_size,
        "backbone": cfg.model.backbone.name,
        "timed_steps": len(dts),
        "median_step_s": statistics.median(dts),
        "images_per_s": batch / statistics.median(dts),
        "images_per_s_mean": batch * len(dts) / sum(dts),
        "peak_gpu_gib": torch.cuda.max_memory_allocated() / 2**30 if cuda else None,
    }


def markdown(result: dict[str, Any]) -> str:
    """The training section of ``docs/benchmarks.md``."""
    m, s = result["machine"], result["setting"]
    rows = [
        f"| {r['variant']} | {r['backbone']} @ {r['img_size']} | {r['batch_size']} | "
        f"{r['images_per_s']:.1f} | {r['images_per_s_mean']:.1f} | "
        + (f"{r['peak_gpu_gib']:.1f} |" if r["peak_gpu_gib"] is not None else "– |")
        for r in result["variants"]
    ]
    device = m["cuda"] or f"CPU {m['cpu']} ({m['torch_threads']} torch threads)"
    return "\n".join([
        f"Setting `{s['name']}`, {result['steps']} timed steps after {result['warmup']} "
        f"warm-up, {result['workers']} loader workers, on {device}; {m['date_utc']}, "
        f"torch {m['torch']}, git {m['git']}, load average at start {m['load_average_start']}.",
        "",
        "| variant | backbone | batch | images/s (median step) | images/s (mean) | peak GPU GiB |",
        "| --- | --- | --- | --- | --- | --- |",
        *rows,
        "",
        f"Command: `{result['command']}`",
    ])  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--setting", choices=sorted(SETTINGS), default="tiny")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS))
    parser.add_argument("--data", type=Path, help="SPEED+ root (default: generate a small one)")
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--threads", type=int)
    parser.add_argument("--n-train", type=int, default=96, help="images of the generated root")
    parser.add_argument("--write-docs", action="store_true", help="update docs/benchmarks.md")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    setting = SETTINGS[args.setting]
    threads = set_threads(args.threads)
    machine = machine_info(threads)
    with tempfile.TemporaryDirectory(prefix="bench-train-data-") as tmp:
        root = args.data or synthetic_root(Path(tmp) / "root", args.n_train)
        rows = [
            measure_variant(setting, v, root, args.steps, args.warmup, args.workers)
            for v in args.variants
        ]
    result = {
        "machine": machine, "setting": setting.to_dict(), "steps": args.steps,
        "warmup": args.warmup, "workers": args.workers, "variants": rows,
        "command": " ".join(["python", *sys.argv]),
    }  # fmt: skip
    print(json.dumps(rows, indent=2))
    print(f"results: {write_json(result, RESULTS_DIR, f'train-{args.setting}')}")
    if args.write_docs:
        DOCS.write_text(
            replace_section(DOCS.read_text() if DOCS.exists() else "", "train", markdown(result))
        )
        print(f"updated {DOCS}")


if __name__ == "__main__":
    main()
