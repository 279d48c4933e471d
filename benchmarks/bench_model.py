"""PAID-ViT model benchmarks: inference overhead over the bare backbone; G3 vs G0 training step.

Usage::

    .venv/bin/python benchmarks/bench_model.py [--setting tiny|full] [--backbone NAME]
        [--img-size S] [--batch B] [--threads N] [--repeats R] [--only inference|training]
        [--write-docs]
    .venv/bin/python benchmarks/bench_model.py --model-card   # params and FLOPs per variant

* **Inference overhead**: the PAID-ViT inference path (G3 in eval mode: backbone, IDTD
  structure stream, PAUP, pose head) against timm's bare ``forward_features`` of the
  *same* backbone instance on the same batch, under ``torch.inference_mode``. Goal ≤ 5 %.
* **Training step**: one optimizer step (objective, backward, AdamW) of G3 with its
  views (plain and rotated with gradient, the weak L_ppc teacher without; the extra
  views on ``loss.consistency_fraction`` of the batch) against one G0 step (plain view
  only) on the same batch size. Goal ≤ 2.2×.
  G3 with ``consistency_fraction=1`` is timed too, for reference.

Both comparisons are timed interleaved in one process (see ``common``) and reported as
three ratios: median wall-clock time, process CPU time of the best round (with one torch
thread, the time on an idle core), and FLOPs from ``torch.utils.flop_counter``.
``--write-docs`` replaces this run's own ``bench:model-<setting>[-<only>]`` section of
``docs/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import time
from collections.abc import Callable
from typing import Any

from common import (  # first: it sets OMP_WAIT_POLICY=PASSIVE before torch loads
    REPO_ROOT,
    SETTINGS,
    Setting,
    build_stage_model,
    machine_info,
    ratio,
    replace_section,
    set_threads,
    time_interleaved,
)

# isort: split
import torch

logger = logging.getLogger(__name__)
DOCS = REPO_ROOT / "docs" / "benchmarks.md"
MODEL_CARD_VARIANTS = ("g0", "g1", "g2", "g3", "t1_raw_z", "t3_s_l")


def count_flops(fn: Callable[[], object]) -> int:
    """FLOPs of one call (the CPU attention kernels counted as in ``bench_flops``)."""
    from bench_flops import count_flops as _count

    return _count(fn)


def inference_workloads(setting: Setting) -> dict[str, Callable[[], object]]:
    """``bare_forward_features`` and ``paidvit_inference`` on one model and batch."""
    model = build_stage_model(setting, "g3")[0].eval()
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

    model, cfg = build_stage_model(setting, stage, *extra)
    model.train()
    objective = PaidVitObjective(cfg.loss, cfg.model)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-5)
    batch = synthetic_batch(
        setting.batch_size, img_size=model.img_size, mask_size=model.mask_size[0],
        num_illum=len(ILLUM_TARGET_NAMES), weak=cfg.data.paired_views,
        rotated=cfg.data.se2_view, rotation_target=cfg.model.rotation_target,
    )  # fmt: skip

    def step() -> None:
        loss = objective(model, batch)
        optimizer.zero_grad(set_to_none=True)
        loss.total.backward()
        optimizer.step()

    return step


def _compare(fns: dict[str, Callable[[], object]], setting: Setting) -> dict[str, Any]:
    """FLOPs, wall-clock and process CPU seconds of each callable, timed interleaved.

    With one torch thread the process CPU time of the best round approximates the time
    on an idle core: the steadier figure when the cores are shared with other jobs.
    """
    flops = {name: count_flops(fn) for name, fn in fns.items()}
    cpu: dict[str, list[float]] = {name: [] for name in fns}

    def cpu_timed(name: str) -> Callable[[], None]:
        def run() -> None:
            start = time.process_time()
            fns[name]()
            cpu[name].append(time.process_time() - start)

        return run

    timings = time_interleaved(
        {name: cpu_timed(name) for name in fns}, warmup=setting.warmup, repeats=setting.repeats
    )
    return {
        name: {
            "flops": flops[name],
            "cpu_min_s": min(cpu[name][setting.warmup :]),
            **timings[name].to_dict(),
        }
        for name in fns
    }


def _ratios(rows: dict[str, Any], num: str, den: str) -> dict[str, float]:
    return {
        "time": ratio(rows[num]["median_s"], rows[den]["median_s"]),
        "cpu": ratio(rows[num]["cpu_min_s"], rows[den]["cpu_min_s"]),
        "flops": ratio(rows[num]["flops"], rows[den]["flops"]),
    }


def measure_inference(setting: Setting) -> dict[str, Any]:
    """PAID-ViT inference path vs bare ``forward_features``: rows and overheads (ratio − 1)."""
    rows = _compare(inference_workloads(setting), setting)
    r = _ratios(rows, "paidvit_inference", "bare_forward_features")
    return {
        "inference": rows,
        "inference_overhead": r["time"] - 1,
        "inference_overhead_cpu": r["cpu"] - 1,
        "inference_overhead_flops": r["flops"] - 1,
    }


def measure_training(setting: Setting) -> dict[str, Any]:
    """G3 step (consistency fraction 0.5 and 1.0) vs G0 step: rows and ratios."""
    steps = {
        "g0_step": train_step_workload(setting, "g0"),
        "g3_step": train_step_workload(setting, "g3", "loss.consistency_fraction=0.5"),
        "g3_step_fraction_1": train_step_workload(setting, "g3", "loss.consistency_fraction=1.0"),
    }
    rows = _compare(steps, setting)
    result: dict[str, Any] = {"training": rows}
    for key, row in (("g3_over_g0", "g3_step"), ("g3_f1_over_g0", "g3_step_fraction_1")):
        r = _ratios(rows, row, "g0_step")
        result.update({key: r["time"], f"{key}_cpu": r["cpu"], f"{key}_flops": r["flops"]})
    return result


def measure(setting: Setting) -> dict[str, Any]:
    """Both comparisons."""
    return {**measure_inference(setting), **measure_training(setting)}


def _signed(x: float) -> str:
    return f"{100 * x:+.1f} %"


def format_result(setting: Setting, result: dict[str, Any], info: dict[str, Any]) -> str:
    """A Markdown block for ``docs/benchmarks.md``."""
    table = []
    if "inference" in result:
        inf = result["inference"]
        o = [_signed(result[f"inference_overhead{k}"]) for k in ("", "_cpu", "_flops")]
        table += [
            ("bare timm `forward_features`", inf["bare_forward_features"], "1", "1", "1", ""),
            ("PAID-ViT inference path (G3, eval)", inf["paidvit_inference"], *o, "≤ +5 %"),
        ]
    if "training" in result:
        tr = result["training"]
        g3 = [f"{result[f'g3_over_g0{k}']:.2f}×" for k in ("", "_cpu", "_flops")]
        f1 = [f"{result[f'g3_f1_over_g0{k}']:.2f}×" for k in ("", "_cpu", "_flops")]
        table += [
            ("G0 training step (plain view)", tr["g0_step"], "1", "1", "1", ""),
            ("G3 training step (fraction 0.5)", tr["g3_step"], *g3, "≤ 2.2×"),
            ("G3 training step (fraction 1.0)", tr["g3_step_fraction_1"], *f1, "ref."),
        ]
    lines = [
        f"**{setting.name}**: `{' '.join(setting.overrides)}`, batch {setting.batch_size}, "
        f"{setting.repeats} interleaved rounds after {setting.warmup} warm-up; "
        f"{info['cpu']}, {info['available_cores']} cores (shared), {info['torch_threads']} "
        f"torch threads, OMP_WAIT_POLICY {info.get('omp_wait_policy')}, torch {info['torch']}, "
        f"{info['date_utc']}, git {info['git']}, load average at start "
        f"{info['load_average_start']}.",
        "",
        "| measurement | wall (median) | CPU (best round) | GFLOP | ratio wall | ratio CPU "
        "| ratio FLOPs | goal |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for label, row, *ratios in table:
        wall = f"{1e3 * row['median_s']:.1f} ms (spread {100 * row['spread']:.0f} %)"
        cpu = f"{1e3 * row['cpu_min_s']:.1f} ms"
        lines.append(_md_row(label, wall, cpu, f"{row['flops'] / 1e9:.2f}", *ratios))
    return "\n".join(lines)


def _md_row(*cells: str) -> str:
    return "| " + " | ".join(cells) + " |"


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
        model, _ = build_stage_model(setting, stage)
        image = torch.randn(1, 3, model.img_size, model.img_size)
        with torch.no_grad():
            inference = count_flops(lambda m=model, x=image: m.eval()(x))
            training = count_flops(lambda m=model, x=image: m.train()(x))
        params = (count_parameters(model) / 1e6, count_parameters(model.backbone) / 1e6)
        rows.append(
            _md_row(stage, *(f"{x:.2f}" for x in (*params, inference / 1e9, training / 1e9)))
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
    parser.add_argument("--only", choices=("inference", "training"), help="one comparison")
    parser.add_argument("--write-docs", action="store_true", help="update docs/benchmarks.md")
    parser.add_argument("--model-card", action="store_true", help="print the model-card table")
    args = parser.parse_args()
    threads = set_threads(args.threads)
    if args.model_card:
        print(model_card())
        return
    setting = _customised(SETTINGS[args.setting], args)
    info = machine_info(threads)
    measures = {"inference": measure_inference, "training": measure_training}
    chosen = [measures[args.only]] if args.only else list(measures.values())
    result: dict[str, Any] = {}
    for fn in chosen:
        result.update(fn(setting))
    block = format_result(setting, result, info)
    print(block)
    if args.write_docs:
        _write_docs(setting.name + (f"-{args.only}" if args.only else ""), block, args)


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


def _write_docs(name: str, block: str, args: argparse.Namespace) -> None:
    """Replace this run's own section of ``docs/benchmarks.md`` (nothing else)."""
    command = " ".join(
        f"--{k.replace('_', '-')} {v}" if v is not True else f"--{k.replace('_', '-')}"
        for k, v in vars(args).items()
        if v not in (None, False)
    )
    block += f"\n\nCommand: `.venv/bin/python benchmarks/bench_model.py {command}`"
    text = DOCS.read_text() if DOCS.is_file() else "# Benchmarks\n"
    DOCS.write_text(replace_section(text, f"model-{name}", block))
    print(f"wrote the model-{name} section of {DOCS}")


if __name__ == "__main__":
    main()
