"""End-to-end training throughput of ``paidvit.train.train`` per variant (images/s, memory).

Usage::

    .venv/bin/python benchmarks/bench_train.py [--setting tiny|full] [--variants g0 g1 g2 g3]
        [--data ROOT] [--steps N] [--warmup W] [--workers K] [--threads T] [--write-docs]

For each variant (``configs/<variant>.yaml`` at the setting's backbone, input size and
batch, see ``common.SETTINGS``) this runs the real training loop — data loading and
augmentation, the objective on every view the variant uses, backward, clipping, the
per-step all-reduce, AdamW, EMA, logging — for ``W + N`` optimizer steps into a
temporary run folder, and times the interval between consecutive ``train`` records
(``train.log_every_steps=1``; a benchmark-only hook on ``MetricsLog.log`` reads the wall
and CPU clocks at each record). Reported:

* ``images_per_s``: batch / median step time over the ``N`` timed steps (steady state;
  a step that happens to hold an epoch-end checkpoint does not move the median);
* ``images_per_s_mean``: ``N × batch`` / the wall time of those steps (everything in);
* ``images_per_cpu_s``: ``N × batch`` / the process CPU time of those steps — on a
  shared CPU with one torch thread and ``--workers 0`` close to the idle-machine rate;
* ``peak_gpu_gib``: ``torch.cuda.max_memory_allocated`` of the run (GPU only).

"Images" are plain-view images (the batch size); G3 also runs its weak teacher and
rotated views on ``loss.consistency_fraction`` of them. Without ``--data`` a small synthetic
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
import time
from pathlib import Path
from typing import Any

import torch

from common import (
    REPO_ROOT,
    RESULTS_DIR,
    SETTINGS,
    Setting,
    load_average,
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


class _StepClock:
    """Wall and process-CPU time at every ``train`` record of the run (one per update).

    Instruments :meth:`paidvit.train.run_dir.MetricsLog.log` for the benchmark only; the
    interval between two records holds everything the loop does for one step, data
    loading included.
    """

    def __init__(self) -> None:
        from paidvit.train.run_dir import MetricsLog

        self.wall: list[float] = []
        self.cpu: list[float] = []
        self._cls, self._original = MetricsLog, MetricsLog.log
        clock = self

        def log(self, event: str, step: int, **values: Any) -> None:
            if event == "train":
                clock.wall.append(time.perf_counter())
                clock.cpu.append(time.process_time())
            clock._original(self, event, step, **values)

        MetricsLog.log = log  # type: ignore[method-assign]

    def close(self) -> None:
        self._cls.log = self._original  # type: ignore[method-assign]

    @staticmethod
    def deltas(stamps: list[float], skip: int) -> list[float]:
        return [b - a for a, b in zip(stamps, stamps[1:], strict=False)][skip:]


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
    clock = _StepClock()
    try:
        with tempfile.TemporaryDirectory(prefix=f"bench-train-{variant}-") as tmp:
            train(cfg, Path(tmp) / "run")
    finally:
        clock.close()
    wall, cpu = clock.deltas(clock.wall, warmup), clock.deltas(clock.cpu, warmup)
    batch = cfg.train.batch_size
    return {
        "variant": variant,
        "batch_size": batch,
        "img_size": cfg.model.backbone.img_size,
        "backbone": cfg.model.backbone.name,
        "timed_steps": len(wall),
        "median_step_s": statistics.median(wall),
        "images_per_s": batch / statistics.median(wall),
        "images_per_s_mean": batch * len(wall) / sum(wall),
        "images_per_cpu_s": batch * len(cpu) / sum(cpu),
        "peak_gpu_gib": torch.cuda.max_memory_allocated() / 2**30 if cuda else None,
    }


def markdown(result: dict[str, Any]) -> str:
    """The training section of ``docs/benchmarks.md``."""
    m, s = result["machine"], result["setting"]
    rows = [
        f"| {r['variant']} | {r['backbone']} @ {r['img_size']} | {r['batch_size']} | "
        f"{r['images_per_s']:.1f} | {r['images_per_s_mean']:.1f} | {r['images_per_cpu_s']:.1f} | "
        + (f"{r['peak_gpu_gib']:.1f} |" if r["peak_gpu_gib"] is not None else "– |")
        for r in result["variants"]
    ]
    device = m["cuda"] or f"CPU {m['cpu']} ({m['torch_threads']} torch threads)"
    return "\n".join([
        f"Setting `{s['name']}`, {result['steps']} timed steps after {result['warmup']} "
        f"warm-up, {result['workers']} loader workers, on {device}; {m['date_utc']}, "
        f"torch {m['torch']}, git {m['git']}, load average (1, 5, 15 min) "
        f"{m['load_average_start']} at the start and {result['load_average_end']} at the end.",
        "",
        "| variant | backbone | batch | images/s (median step) | images/s (mean) "
        "| images per CPU-second | peak GPU GiB |",
        "| --- | --- | --- | --- | --- | --- | --- |",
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
        "load_average_end": load_average(), "command": " ".join(["python", *sys.argv]),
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
