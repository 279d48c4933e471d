"""Samples per second of one data-loading worker, before and after the device augmentation.

Usage::

    .venv/bin/python benchmarks/bench_data.py [--n 24] [--batch 8] [--data DIR]
        [--repeats 3] [--gpu-json FILE] [--profile] [--write-docs]

On 1920×1200 SPEED+-layout images of the synthetic generator (grey JPEGs and PNG masks;
generated once into ``--data``, default ``/tmp/paidvit-bench-data``), this times what one
DataLoader worker does — ``PoseDataset.__getitem__`` for every sample of an epoch and
the collation into batches of ``--batch`` — in this process, with one OpenCV and one
torch thread, for

* **G0** (``configs/g0.yaml``: one view, no FPM, no mask head) and **G3**
  (``configs/g3.yaml``: the plain and the weak view of one crop, the SE(2) view, FPM,
  mask targets), ViT-B/16 input (224 px, mask 56), reduced-scale JPEG decoding on;
* **before**: the worker decodes the PNG mask, builds mask targets in every stage and
  applies the photometric augmentation and FPM itself and decodes whole JPEGs
  (``data.augment_device: cpu``, ``data.mask_index: false``, ``data.thumb_index: false``,
  ``data.region_decode: false``); **after**: only the part of the JPEG the views read
  is decoded (``data.region_decode``), the mask's box and
  pixels come from the split's mask index and the FPM partner from its thumbnail index
  (raw JPEGs; both written beside the labels once), mask targets only where the stage
  has a mask head, and the worker ships the drawn augmentation for the device
  (``augment_device`` on a GPU);
* raw JPEGs and the crop cache (``paidvit data cache``, S = 512, region 2.5).

It also times the batched torch augmentation (``DeviceAugment``) on this CPU, one
thread, on the collated "after" batches: its cost per sample (all views) is what a
training process on a CPU pays, and an upper bound of what it costs a GPU. Every round
runs every variant once (a new epoch each time), interleaved (``common.time_interleaved``).
Rates: ``n`` over the median round's *process CPU time* (on shared cores what one idle
core = one worker does) and over its wall-clock time.

**Workers per GPU**: a GPU training at R samples/s needs R ÷ (samples per CPU-second)
workers. R is read from the newest ``gpu_check`` result (``--gpu-json``, default the
newest ``benchmarks/results/gpu-check-*.json``) when one exists; otherwise it is the
estimate :data:`H100_ESTIMATE` (stated in the table). Results go to
``benchmarks/results/data-<timestamp>.json``; ``--write-docs`` rewrites the
``bench:data`` section of ``docs/benchmarks.md``.
"""

from __future__ import annotations

import common  # noqa: F401  (first: OMP_WAIT_POLICY=PASSIVE before torch loads)

# isort: split

import argparse
import importlib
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
from paidvit import files
from paidvit.config import load_config
from paidvit.data import PoseDataset, build_crop_cache, collate_pose_batch, open_speedplus
from paidvit.data.decoding import REGION_DECODING
from paidvit.data.mask_index import (
    MaskIndex,
    index_folder_in_root,
    open_mask_indexes,
    write_mask_index,
)
from paidvit.data.thumb_index import ThumbIndex, thumb_folder_in_root, write_thumb_index

IMAGE_SIZE = (1920, 1200)
IMG, PATCH = 224, 16
IMAGENET = ((0.485, 0.456, 0.406), (0.229, 0.224, 0.225))
GOALS = {("g3", "raw"): 250.0, ("g3", "cache"): 600.0}
"""CPU side of one worker after the change, G3 samples per CPU-second (issue 16)."""
H100_ESTIMATE = {"g0": 2500.0, "g3": 1450.0}
"""Training samples/s of ViT-B/16 at 224 in bf16 on one H100 SXM — an ESTIMATE until
``gpu_check`` has run: 989 TFLOP/s dense bf16 at ≈ 35 % MFU over 105 GFLOP per G0
training image (``torch.utils.flop_counter``, forward + backward) ≈ 3 300/s, rounded
down to 2 500 (timm's published A100 ViT-B/16 training rates ≈ 1 100/s, × 2.3 for an
H100); a G3 sample costs 1.72× a G0 sample's FLOPs (docs/benchmarks.md, Model) ≈ 1 450/s."""
VARIANTS = {"raw, before": (False, False), "raw, after": (False, True),
            "cache, before": (True, False), "cache, after": (True, True)}  # fmt: skip
"""Row name → (crop cache, after the change)."""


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
    root: Path,
    stage: str,
    cache: Path | None,
    after: bool = True,
    img: int = IMG,
    patch: int = PATCH,
) -> PoseDataset:
    """The training dataset of ``stage`` on ``root`` at input side ``img`` (patch ``patch``),
    as the pipeline was before the device augmentation or as it is after it."""
    cfg = load_config(CONFIGS / f"{stage}.yaml")
    cfg.data.region_decode = after
    opened = open_speedplus(root)
    records = opened.split("train")
    index, thumbs = None, None
    if after and cache is None:  # the indexes beside the labels (`data check --write-index`)
        folder = index_folder_in_root(opened, "train")
        index = next((i for i in open_mask_indexes(opened, "train") if i.folder == folder), None)
        if index is None or index.stale(records):  # none, of an older version, or stale
            index = MaskIndex(write_mask_index(records, folder, progress=False))
        thumbs = _thumb_index(opened, records) if cfg.data.thumb_index else None
    return PoseDataset(
        records, opened.camera, data_cfg=cfg.data, augment_cfg=cfg.augment, img_size=img,
        patch_size=patch, mean=IMAGENET[0], std=IMAGENET[1], train=True, seed=0, cache=cache,
        mask_index=index, thumb_index=thumbs, mask_targets=cfg.loss.mask > 0 or not after,
        rotated_mask=not after, augment_on_device=after,
    )  # fmt: skip


def _thumb_index(opened, records) -> ThumbIndex:
    """The training split's thumbnail index beside its labels (`data check --write-thumbs`),
    written when missing or stale."""
    folder = thumb_folder_in_root(opened, "train")
    try:
        index = ThumbIndex(folder)
        if not index.stale(records):
            return index
    except (OSError, ValueError):
        pass  # none, of an older version, or unreadable
    return ThumbIndex(write_thumb_index(records, folder, opened.camera.image_size, progress=False))


class EpochRunner:
    """Loads and collates every sample of the next epoch per call; records the process CPU
    seconds and keeps the last epoch's batches."""

    def __init__(self, ds: PoseDataset, batch: int) -> None:
        self.ds, self.batch, self.epochs, self.cpu_s = ds, batch, itertools.count(), []
        self.batches: list = []

    def __call__(self) -> None:
        epoch, start = next(self.epochs), time.process_time()
        samples = [self.ds[(epoch, i)] for i in range(len(self.ds))]
        self.batches = [collate_pose_batch(samples[i : i + self.batch])
                        for i in range(0, len(samples), self.batch)]  # fmt: skip
        self.cpu_s.append(time.process_time() - start)


class DeviceAugmentRunner:
    """Applies the batched augmentation to the batches an "after" runner last produced."""

    def __init__(self, loader: EpochRunner) -> None:
        self.loader, self.augment, self.cpu_s = loader, loader.ds.device_augment(), []

    def __call__(self) -> None:
        start = time.process_time()
        for batch in self.loader.batches:
            self.augment(batch)
        self.cpu_s.append(time.process_time() - start)


def gpu_rates(path: Path | None) -> tuple[dict[str, float], str]:
    """Training samples/s per stage on one GPU (G0, G3) and where they come from: the
    newest GPU-check result (not a smoke run) with its step rates, else the estimate."""
    candidates = [path] if path else sorted(RESULTS_DIR.glob("gpu-check-2*.json"))
    for candidate in reversed(candidates):
        result = json.loads(candidate.read_text())
        steps = result.get("sections", {}).get("steps", {})
        rates = steps.get("loader_reference", {}).get("samples_per_s", {})
        if not result.get("smoke") and {"g0", "g3"} <= set(rates):
            gpu = result["sections"]["environment"].get("gpu")
            return rates, f"measured by gpu_check on {gpu} ({candidate.name}, bf16, batch 24)"
    return H100_ESTIMATE, "ESTIMATED for one H100 SXM (not measured; see bench_data.H100_ESTIMATE)"


def measure(args: argparse.Namespace, cache: Path) -> dict:
    runners = {}
    for stage, (name, (use_cache, after)) in itertools.product(("g0", "g3"), VARIANTS.items()):
        ds = dataset(args.data, stage, cache if use_cache else None, after)
        runners[f"{stage}|{name}"] = EpochRunner(ds, args.batch)
    for stage in ("g0", "g3"):
        runners[f"{stage}|device augment"] = DeviceAugmentRunner(runners[f"{stage}|raw, after"])
    timings = time_interleaved(runners, warmup=1, repeats=args.repeats)
    rates, source = gpu_rates(args.gpu_json)
    rows = []
    for key, runner in runners.items():
        stage, name = key.split("|")
        cpu = statistics.median(runner.cpu_s[1:])
        rows.append({"stage": stage, "source": name, "samples_per_cpu_s": args.n / cpu,
                     "samples_per_s": timings[key].rate(args.n), "timing": timings[key].to_dict(),
                     "workers_per_gpu": rates[stage] * cpu / args.n})  # fmt: skip
    return {"rows": rows, "gpu_rates": rates, "gpu_rate_source": source}


def _row(row: dict, rows: list[dict]) -> str:
    stage, source, cpu = row["stage"], row["source"], row["samples_per_cpu_s"]
    if source == "device augment":
        return (f"| {stage.upper()} | batched torch augmentation (CPU, 1 thread) | {cpu:.0f} | "
                f"{1000 / cpu:.2f} | {row['samples_per_s']:.0f} | | | |")  # fmt: skip
    kind, when = source.split(", ")
    goal = GOALS.get((stage, kind)) if when == "after" else None
    before = next(r for r in rows if r["stage"] == stage and r["source"] == f"{kind}, before")
    gain = cpu / before["samples_per_cpu_s"]
    return (f"| {stage.upper()} | {source} | {cpu:.0f} | {1000 / cpu:.1f} | "
            f"{row['samples_per_s']:.0f} | {f'≥ {goal:.0f}' if goal else ''} | {gain:.2f} | "
            f"{row['workers_per_gpu']:.1f} |")  # fmt: skip


def markdown(result: dict) -> str:
    m = result["machine"]
    rates = ", ".join(f"{s.upper()} {r:.0f}" for s, r in result["gpu_rates"].items())
    lines = [
        f"{result['n']} images of {IMAGE_SIZE[0]}×{IMAGE_SIZE[1]} (generator, seed 0), batches "
        f"of {result['batch']}, {result['repeats']} timed rounds after 1 warm-up, one process "
        f"with 1 OpenCV and 1 torch thread, on CPU {m['cpu']}; {m['date_utc']}, torch "
        f"{m['torch']}, git {m['git']}, load average (1, 5, 15 min) "
        f"{m['load_average_start']} at the start and {result['load_average_end']} at the end. "
        f"GPU training rate (samples/s): {rates}, {result['gpu_rate_source']}. *After* "
        f"decodes {result.get('region_decoding', 'whole JPEGs (no record)')}.",
        "",
        "| pipeline | source | samples per CPU-second | CPU ms/sample | samples/s (wall) "
        "| goal | × before (CPU) | workers per GPU |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    lines += [_row(row, result["rows"]) for row in result["rows"]]
    lines += ["", f"Command: `python benchmarks/bench_data.py --n {result['n']} "
              f"--repeats {result['repeats']} --write-docs`"]  # fmt: skip
    return "\n".join(lines)


PARTS: dict[str, tuple[str, str]] = {
    "decode the sample's JPEG": ("paidvit.data.sources:RawSource", "decode"),
    "decode the FPM partner (1/8)": ("paidvit.data.sources:RawSource", "partner"),
    "mask outline and pixels (index or PNG)": ("paidvit.data.sources:RawSource", "_mask"),
    "open the cached region and mask": ("paidvit.data.cache:CacheSource", "open"),
    "cache coverage of the views": ("paidvit.data.cache", "_covered"),
    "crop geometry of the views": ("paidvit.data.dataset", "view_geometry"),
    "warps": ("paidvit.data.dataset", "warp"),
    "pose, keypoint and mask targets": ("paidvit.data.dataset:PoseDataset", "_targets"),
    "draw the augmentation": ("paidvit.data.dataset", "draw_view_augment"),
    "collate": ("paidvit.data.loader", "_stack_views"),
}  # fmt: skip
"""Where a sample's time goes: label → (module[:class], function), timed by a wrapper
that reads the process CPU clock around each call (about a microsecond per call)."""


def _owner(path: str):
    module, _, cls = path.partition(":")
    owner = importlib.import_module(module)
    return getattr(owner, cls) if cls else owner


def profile(args: argparse.Namespace, stage: str, source: str, rounds: int = 5) -> None:
    """CPU ms per sample of each of :data:`PARTS` in the "after" pipeline of ``stage``:
    the fastest of ``rounds`` epochs for each part and for the whole (load on shared cores
    only ever adds time), and the rest ("other": seeds, sample assembly, packing)."""
    cache = args.data.parent / f"{args.data.name}-cache" if source == "cache" else None
    runner = EpochRunner(dataset(args.data, stage, cache, True), args.batch)
    runner()
    owners = {label: (_owner(path), name) for label, (path, name) in PARTS.items()}
    saved = {label: getattr(owner, name) for label, (owner, name) in owners.items()}
    spent = dict.fromkeys(PARTS, 0.0)
    best = dict.fromkeys(PARTS, float("inf"))

    def timed(label: str, fn):
        def wrapper(*a, **kw):
            start = time.process_time()
            try:
                return fn(*a, **kw)
            finally:
                spent[label] += time.process_time() - start

        return wrapper

    for label, (owner, name) in owners.items():
        setattr(owner, name, timed(label, saved[label]))
    try:
        for _ in range(rounds):
            spent.update(dict.fromkeys(PARTS, 0.0))
            runner()
            best = {k: min(best[k], spent[k]) for k in PARTS}
    finally:
        for label, (owner, name) in owners.items():
            setattr(owner, name, saved[label])
    total = min(runner.cpu_s[-rounds:])
    print(f"--- {stage.upper()} {source}, after: {1e3 * total / args.n:.2f} CPU ms per sample "
          f"(fastest of {rounds} epochs) ---")  # fmt: skip
    for label, seconds in [*best.items(), ("other", max(total - sum(best.values()), 0.0))]:
        if seconds > 0:
            print(f"{label:42s} {1e3 * seconds / args.n:6.2f} ms  {100 * seconds / total:5.1f} %")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=24, help="images (samples per round)")
    parser.add_argument("--batch", type=int, default=8, help="samples per collated batch")
    parser.add_argument("--data", type=Path, default=Path("/tmp/paidvit-bench-data"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--gpu-json", type=Path, default=None, help="a gpu_check result")
    parser.add_argument("--profile", action="store_true", help="where the time goes (after)")
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    ensure_data(args.data, args.n)
    cache = args.data.parent / f"{args.data.name}-cache"
    if not (cache / "meta.json").is_file():
        build_crop_cache(args.data, cache, splits=["train"], size=512, region=2.5)
    if args.profile:
        for stage, source in itertools.product(("g0", "g3"), ("raw", "cache")):
            profile(args, stage, source)
        return
    machine = machine_info(1)
    region = ("only the region the views read (libjpeg-turbo's crop and skip, the C "
              "extension)" if REGION_DECODING else "whole JPEGs (the region "
              "decoder's C extension is not built)")  # fmt: skip
    result = {"n": args.n, "batch": args.batch, "repeats": args.repeats, "machine": machine,
              **measure(args, cache), "load_average_end": common.load_average(),
              "region_decoding": region}  # fmt: skip
    print(markdown(result))
    print(write_json(result, RESULTS_DIR, "data"))
    if args.write_docs:
        doc = REPO_ROOT / "docs" / "benchmarks.md"
        files.write_text(doc, replace_section(doc.read_text(), "data", markdown(result)))


if __name__ == "__main__":
    main()
