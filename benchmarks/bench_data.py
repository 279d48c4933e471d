"""Samples per second of one data-loading worker: G0 and G3 pipelines, raw JPEGs vs cache.

Usage::

    .venv/bin/python benchmarks/bench_data.py [--n 24] [--data DIR] [--repeats 3]
        [--write-docs]

On 1920×1200 SPEED+-layout images of the synthetic generator (grey JPEGs and PNG masks;
generated once into ``--data``, default ``/tmp/paidvit-bench-data``), this times
``PoseDataset.__getitem__`` in this process — what one DataLoader worker does per
sample: decode, mask, crop geometry, one warp per view, photometric augmentation, FPM,
targets — with one OpenCV and one torch thread, for

* **G0** (``configs/g0.yaml``: one view, no FPM) and **G3** (``configs/g3.yaml``: the
  plain and the weak view of one crop, the SE(2) view, FPM), ViT-B/16 input (224 px, mask 56);
* raw JPEGs with reduced-scale decoding (``data.reduced_decode``, the default), raw
  JPEGs decoded at full scale, and the crop cache (``paidvit data cache``, S = 512,
  region 2.5).

Every round runs every variant once over the ``n`` images (a new epoch each time, so the
augmentation differs), interleaved (``common.time_interleaved``). Two rates: ``n`` over
the median round's wall-clock time, and ``n`` over its median *process CPU time* — on
cores shared with other jobs the second approximates what one idle core (one worker)
does, the first is what this machine did under its load. Collation and the
DataLoader's inter-process transfer are not included. Results go to
``benchmarks/results/data-<timestamp>.json``; ``--write-docs`` rewrites the
``bench:data`` section of ``docs/benchmarks.md``.
"""

from __future__ import annotations

import common  # noqa: F401  (first: OMP_WAIT_POLICY=PASSIVE before torch loads)

# isort: split

import argparse
import itertools
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import cv2
import torch

from common import (
    CONFIGS,
    REPO_ROOT,
    RESULTS_DIR,
    machine_info,
    replace_section,
    time_interleaved,
    write_json,
)
from paidvit.config import load_config
from paidvit.data import PoseDataset, build_crop_cache, open_speedplus

IMAGE_SIZE = (1920, 1200)
IMG, PATCH = 224, 16
IMAGENET = ((0.485, 0.456, 0.406), (0.229, 0.224, 0.225))
GOALS = {"g0": 120.0, "g3": 60.0}
"""Samples/s per worker from raw JPEGs (issue 4); the cache's goal is 4× these."""
VARIANTS = {"raw, reduced decode": (None, True), "raw, full decode": (None, False),
            "cache": ("cache", True)}  # fmt: skip


def ensure_data(root: Path, n: int) -> None:
    """Generate ``n`` 1920×1200 training images into ``root`` unless they are there.

    In a child process: the generator's GL context stays out of this one.
    """
    labels = root / "synthetic" / "train.json"
    if labels.is_file() and len(json.loads(labels.read_text())) >= n:
        return
    code = ("from paidvit.synth import generate_dataset; generate_dataset("
            f"{str(root)!r}, n_train={n}, n_val=0, n_lightbox=0, n_sunlamp=0, "
            f"size={IMAGE_SIZE}, seed=0, progress=False, overwrite=True)")  # fmt: skip
    subprocess.run([sys.executable, "-c", code], check=True)


def dataset(
    root: Path, stage: str, cache: Path | None, reduced: bool, img: int = IMG, patch: int = PATCH
) -> PoseDataset:
    """The training dataset of ``stage`` on ``root`` at input side ``img`` (patch ``patch``)."""
    cfg = load_config(CONFIGS / f"{stage}.yaml", [f"data.reduced_decode={reduced}"])
    opened = open_speedplus(root)
    return PoseDataset(
        opened.split("train"), opened.camera, data_cfg=cfg.data, augment_cfg=cfg.augment,
        img_size=img, patch_size=patch, mean=IMAGENET[0], std=IMAGENET[1], train=True,
        seed=0, cache=cache,
    )  # fmt: skip


class EpochRunner:
    """Loads every sample of the next epoch per call; records the process CPU seconds."""

    def __init__(self, ds: PoseDataset) -> None:
        self.ds, self.epochs, self.cpu_s = ds, itertools.count(), []

    def __call__(self) -> None:
        epoch, start = next(self.epochs), time.process_time()
        for i in range(len(self.ds)):
            self.ds[(epoch, i)]
        self.cpu_s.append(time.process_time() - start)


def markdown(result: dict) -> str:
    m = result["machine"]
    lines = [
        f"{result['n']} images of {IMAGE_SIZE[0]}×{IMAGE_SIZE[1]} (generator, seed 0), "
        f"{result['repeats']} timed rounds after 1 warm-up, one process with 1 OpenCV and "
        f"1 torch thread, on CPU {m['cpu']}; {m['date_utc']}, torch {m['torch']}, "
        f"git {m['git']}, load average (1, 5, 15 min) {m['load_average_start']} at the "
        f"start and {result['load_average_end']} at the end.",
        "",
        "| pipeline | source | samples per CPU-second | CPU ms/sample | samples/s (wall) "
        "| goal | × raw reduced (CPU) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in result["rows"]:
        goal = GOALS[row["stage"]] * (4 if row["source"] == "cache" else 1)
        base = next(r for r in result["rows"] if r["stage"] == row["stage"]
                    and r["source"] == "raw, reduced decode")  # fmt: skip
        cpu = row["samples_per_cpu_s"]
        lines.append(
            f"| {row['stage'].upper()} | {row['source']} | {cpu:.0f} | {1000 / cpu:.1f} | "
            f"{row['samples_per_s']:.0f} | ≥ {goal:.0f} | "
            f"{cpu / base['samples_per_cpu_s']:.2f} |"
        )
    lines += ["", f"Command: `python benchmarks/bench_data.py --n {result['n']} "
              f"--repeats {result['repeats']} --write-docs`"]  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=24, help="images (samples per round)")
    parser.add_argument("--data", type=Path, default=Path("/tmp/paidvit-bench-data"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    ensure_data(args.data, args.n)
    cache = args.data.parent / f"{args.data.name}-cache"
    if not (cache / "meta.json").is_file():
        build_crop_cache(args.data, cache, splits=["train"], size=512, region=2.5)
    machine = machine_info(1)
    runners = {}
    for stage, (name, (use_cache, reduced)) in itertools.product(("g0", "g3"), VARIANTS.items()):
        ds = dataset(args.data, stage, cache if use_cache else None, reduced)
        runners[(stage, name)] = EpochRunner(ds)
    keys = list(runners)
    timings = time_interleaved({f"{s}|{v}": runners[(s, v)] for s, v in keys}, warmup=1,
                               repeats=args.repeats)  # fmt: skip
    rows = [{"stage": s, "source": v, "samples_per_s": timings[f"{s}|{v}"].rate(args.n),
             "samples_per_cpu_s": args.n / statistics.median(runners[(s, v)].cpu_s[1:]),
             "timing": timings[f"{s}|{v}"].to_dict()} for s, v in keys]  # fmt: skip
    result = {"n": args.n, "repeats": args.repeats, "machine": machine, "rows": rows,
              "load_average_end": common.load_average()}  # fmt: skip
    print(markdown(result))
    print(write_json(result, RESULTS_DIR, "data"))
    if args.write_docs:
        doc = REPO_ROOT / "docs" / "benchmarks.md"
        doc.write_text(replace_section(doc.read_text(), "data", markdown(result)))


if __name__ == "__main__":
    main()
