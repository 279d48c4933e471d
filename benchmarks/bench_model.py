"""PAID-ViT model benchmarks: inference overhead over the bare backbone; G3 vs G0 training step.

Usage::

    .venv/bin/python benchmarks/bench_model.py [--setting tiny|full] [--backbone NAME]
        [--img-size S] [--batch B] [--threads N] [--repeats R] [--write-docs]
    .venv/bin/python benchmarks/bench_model.py --model-card   # params and FLOPs per variant

* **Inference overhead**: the PAID-ViT inference path (G3 in eval mode: backbone, IDTD
  structure stream, PAUP, pose head) against timm's bare ``forward_features`` of the
  *same* backbone instance on the same batch, under ``torch.inference_mode``. Goal ≤ 5 %.
* **Training step**: one optimizer step (objective, backward, AdamW) of G3 with paired
  views (plain + strong + rotated, the extra views on ``loss.consistency_fraction`` of
  the batch) against one G0 step (plain view only) on the same batch size. Goal ≤ 2.2×.
  G3 with ``consistency_fraction=1`` is timed too, for reference.

Both comparisons are timed interleaved in one process (see ``common``) and reported with
FLOPs counted by ``torch.utils.flop_counter`` (a load-independent cross-check).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from collections.abc import Callable
from typing import Any

import torch

from common import (
    REPO_ROOT,
    SETTINGS,
    Setting,
    machine_info,
    ratio,
    replace_section,
    set_threads,
    stage_config,
    time_interleaved,
)

logger = logging.getLogger(__name__)
DOCS = REPO_ROOT / "docs" / "benchmarks.md"
MODEL_CARD_VARIANTS = ("g0", "g1", "g2", "g3", "t1_raw_z", "t3_s_l")


def count_flops(fn: Callable[[], object]) -> int:
    """FLOPs of one call (the CPU attention kernels counted as in ``bench_flops``)."""
    from bench_flops import count_flops as _count

    return _count(fn)


def _build(setting: Setting, stage: str, *extra: str):
    from paidvit.data import ILLUM_TARGET_NAMES
    from paidvit.models import build_model

    cfg = stage_config(setting, stage, *extra)  # type: ignore[arg-type]
    torch.manual_seed(0)
    return build_model(cfg.model, len(ILLUM_TARGET_NAMES)), cfg


def inference_workloads(setting: Setting) -> dict[str, Callable[[], object]]:
    """``bare_forward_features`` and ``paidvit_inference`` on one model and batch."""
    model, _ = _build(setting, "g3")
    model.eval()
    image = torch.randn(setting.batch_size, 3, model.img_size, model.img_size)

    def bare() -> None:
        with torch.inference_mode():
            model.backbone.raw_features(image)

    def paidvit() -> None:
        with torch.inference_mode():
            model(image)

    return {"bare_forward_features": bare, "paidvit_inference": paidvit}


def train_step_workload(setting: Setting, stage: str = "g3", *extra: str) -> Callable[[], None]:
    """One training step (objective, backward, AdamW step) of ``stage`` on a fixed batch."""
    from paidvit.data import ILLUM_TARGET_NAMES
    from paidvit.losses import PaidVitObjective
    from paidvit.models.synthetic import synthetic_batch

    model, cfg = _build(setting, stage, *extra)
    model.train()
    objective = PaidVitObjective(cfg.loss, cfg.model)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-5)
    batch = synthetic_batch(
        setting.batch_size, img_size=model.img_size, mask_size=model.mask_size[0],
        num_illum=len(ILLUM_TARGET_NAMES), strong=cfg.data.paired_views,
        rotated=cfg.data.se2_view, rotation_target=cfg.model.rotation_target,
    )  # fmt: skip

    def step() -> None:
        loss = objective(model, batch)
        optimizer.zero_grad(set_to_none=True)
        loss.total.backward()
        optimizer.step()

    return step


def _compare(fns: dict[str, Callable[[], object]], setting: Setting) -> dict[str, Any]:
    flops = {name: count_flops(fn) for name, fn in fns.items()}
    timings = time_interleaved(fns, warmup=setting.warmup, repeats=setting.repeats)
    return {name: {"flops": flops[name], **timings[name].to_dict()} for name in fns}


def measure_inference(setting: Setting) -> dict[str, Any]:
    """PAID-ViT inference path vs bare ``forward_features``; overhead in time and FLOPs."""
    inference = _compare(inference_workloads(setting), setting)
    bare, paid = inference["bare_forward_features"], inference["paidvit_inference"]
    return {
        "inference": inference,
        "inference_overhead": ratio(paid["median_s"], bare["median_s"]) - 1,
        "inference_overhead_flops": ratio(paid["flops"], bare["flops"]) - 1,
    }


def measure_training(setting: Setting) -> dict[str, Any]:
    """G3 training steps (fraction 0.5 and 1.0) vs a G0 step; ratios in time and FLOPs."""
    steps = {
        "g0_step": train_step_workload(setting, "g0"),
        "g3_step": train_step_workload(setting, "g3"),
        "g3_step_fraction_1": train_step_workload(setting, "g3", "loss.consistency_fraction=1.0"),
    }
    training = _compare(steps, setting)
    g0 = training["g0_step"]
    return {
        "training": training,
        "g3_over_g0": ratio(training["g3_step"]["median_s"], g0["median_s"]),
        "g3_over_g0_flops": ratio(training["g3_step"]["flops"], g0["flops"]),
        "g3_f1_over_g0": ratio(training["g3_step_fraction_1"]["median_s"], g0["median_s"]),
        "g3_f1_over_g0_flops": ratio(training["g3_step_fraction_1"]["flops"], g0["flops"]),
    }


def measure(setting: Setting) -> dict[str, Any]:
    """Both comparisons; ratios at the median time and in FLOPs."""
    return {**measure_inference(setting), **measure_training(setting)}


def _ms(row: dict[str, Any]) -> str:
    return f"{1e3 * row['median_s']:.1f} ms (spread {100 * row['spread']:.0f} %)"


def format_result(setting: Setting, result: dict[str, Any], info: dict[str, Any]) -> str:
    """A Markdown block for ``docs/benchmarks.md``."""
    inf, tr = result["inference"], result["training"]
    lines = [
        f"**{setting.name}**: `{' '.join(setting.overrides)}`, batch {setting.batch_size}, "
        f"{setting.repeats} interleaved rounds after {setting.warmup} warm-up; "
        f"{info['cpu']}, {info['available_cores']} cores, {info['torch_threads']} torch "
        f"threads, torch {info['torch']}, {info['date_utc']}, git {info['git']}, load average "
        f"at start {info['load_average_start']}.",
        "",
        "| measurement | time (median) | GFLOP | ratio (time) | ratio (FLOPs) | goal |",
        "| --- | --- | --- | --- | --- | --- |",
        f"| bare timm `forward_features` | {_ms(inf['bare_forward_features'])} | "
        f"{inf['bare_forward_features']['flops'] / 1e9:.2f} | 1 | 1 | |",
        f"| PAID-ViT inference path (G3, eval) | {_ms(inf['paidvit_inference'])} | "
        f"{inf['paidvit_inference']['flops'] / 1e9:.2f} | "
        f"+{100 * result['inference_overhead']:.1f} % | "
        f"+{100 * result['inference_overhead_flops']:.1f} % | ≤ +5 % |",
        f"| G0 training step | {_ms(tr['g0_step'])} | "
        f"{tr['g0_step']['flops'] / 1e9:.2f} | 1 | 1 | |",
        f"| G3 training step (paired views, fraction 0.5) | {_ms(tr['g3_step'])} | "
        f"{tr['g3_step']['flops'] / 1e9:.2f} | {result['g3_over_g0']:.2f}× | "
        f"{result['g3_over_g0_flops']:.2f}× | ≤ 2.2× |",
        f"| G3 training step (fraction 1.0) | {_ms(tr['g3_step_fraction_1'])} | "
        f"{tr['g3_step_fraction_1']['flops'] / 1e9:.2f} | {result['g3_f1_over_g0']:.2f}× | "
        f"{result['g3_f1_over_g0_flops']:.2f}× | (reference) |",
    ]
    return "\n".join(lines)


def model_card() -> str:
    """Markdown table: trainable parameters and forward GFLOPs (1 image) per variant, at the
    paper's ViT-B/16, 224×224."""
    from paidvit.models import count_parameters

    setting = SETTINGS["full"]
    rows = [
        "| variant | parameters (M) | of which backbone (M) | GFLOP inference "
        "| GFLOP training forward |",
        "| --- | --- | --- | --- | --- |",
    ]
    for stage in MODEL_CARD_VARIANTS:
        model, _ = _build(setting, stage)
        image = torch.randn(1, 3, model.img_size, model.img_size)
        with torch.no_grad():
            inference = count_flops(lambda m=model, x=image: m.eval()(x))
            training = count_flops(lambda m=model, x=image: m.train()(x))
        rows.append(
            f"| {stage} | {count_parameters(model) / 1e6:.2f} | "
            f"{count_parameters(model.backbone) / 1e6:.2f} | {inference / 1e9:.2f} | "
            f"{training / 1e9:.2f} |"
        )
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--setting", choices=sorted(SETTINGS), default="tiny")
    parser.add_argument("--backbone", help="timm model name (overrides the setting's)")
    parser.add_argument("--img-size", type=int, help="input side (overrides the setting's)")
    parser.add_argument("--batch", type=int, help="batch size (overrides the setting's)")
    parser.add_argument("--repeats", type=int, help="timed rounds (overrides the setting's)")
    parser.add_argument("--threads", type=int, default=None, help="default: available cores")
    parser.add_argument("--write-docs", action="store_true", help="update docs/benchmarks.md")
    parser.add_argument("--model-card", action="store_true", help="print the model-card table")
    args = parser.parse_args()
    threads = set_threads(args.threads)
    if args.model_card:
        print(model_card())
        return
    setting = _customised(SETTINGS[args.setting], args)
    info = machine_info(threads)
    block = format_result(setting, measure(setting), info)
    print(block)
    if args.write_docs:
        _write_docs(setting.name, block)


def _customised(setting: Setting, args: argparse.Namespace) -> Setting:
    overrides = list(setting.overrides)
    if args.backbone:
        overrides.append(f"model.backbone.name={args.backbone}")
    if args.img_size:
        overrides.append(f"model.backbone.img_size={args.img_size}")
    changes: dict[str, Any] = {"overrides": tuple(overrides)}
    if args.batch:
        changes["batch_size"] = args.batch
    if args.repeats:
        changes["repeats"] = args.repeats
    custom = args.backbone or args.img_size or args.batch
    name = f"{setting.name}-custom" if custom else setting.name
    return dataclasses.replace(setting, name=name, **changes)  # type: ignore[arg-type]


def _write_docs(name: str, block: str) -> None:
    text = DOCS.read_text() if DOCS.is_file() else "# Benchmarks\n"
    DOCS.write_text(replace_section(text, f"model-{name}", block))
    print(f"wrote the model-{name} section of {DOCS}")


if __name__ == "__main__":
    main()
