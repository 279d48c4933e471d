"""The CPU lab's training step with timm's stem max pooling and with paidvit's, per thread count.

Usage::

    .venv/bin/python benchmarks/bench_stem.py [--data ROOT] [--threads 1 2] [--rounds N]
        [--warmup W] [--write-docs [--doc PATH]]

The lab's model (``configs/lab_cpu.yaml``: the hybrid ViT-Ti at 96 px, G3, batch 16) is
built twice with the same weights: once with timm's ``MaxPool2dSame`` in its ResNet stem
(NCHW ``max_pool2d``, a scalar loop on the CPU) and once with
:class:`paidvit.models.fastpool.FastMaxPool2d` (what ``paidvit`` builds). Timed, in
interleaved rounds (``common.time_interleaved``):

* the pool alone on the stem's activation (16 × 64 × 48 × 48), without gradients (the
  weak teacher's view, evaluation, inference) and forward + backward (training views);
* one training step — the G3 objective on a fixed batch of the lab's training pipeline,
  backward, AdamW — per pool and torch thread count. Data loading is not in it: in
  ``paidvit lab`` one loader worker prepares batches on the side (about 100 ms of one
  core per batch here), which is why the lab times its thread counts in the real loop
  (``paidvit.demo.calibrate.fastest_threads``) rather than trusting this table.

Without ``--data`` a small synthetic SPEED+ root (320×200, 48 training images) is
generated in a temporary folder; the crops are 96 px either way.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
from pathlib import Path
from typing import Any

from common import (
    CONFIGS,
    REPO_ROOT,
    RESULTS_DIR,
    load_average,
    machine_info,
    replace_section,
    time_interleaved,
    write_json,
)

DOCS = REPO_ROOT / "docs" / "benchmarks.md"
BATCH = 16


def _root(data: Path | None, tmp: Path) -> Path:
    if data is not None:
        return data
    import paidvit.train.loop  # noqa: F401 (timm/triton before the EGL context; see tests)
    from paidvit.synth import generate_dataset

    generate_dataset(tmp, n_train=3 * BATCH, n_val=4, n_lightbox=0, n_sunlamp=0,
                     size=(320, 200), seed=0, workers=1, progress=False)  # fmt: skip
    return tmp


def _timm_pools(model) -> int:
    """Put timm's ``MaxPool2dSame`` back where paidvit swapped in its fast pool."""
    from timm.layers.pool2d_same import MaxPool2dSame

    from paidvit.models.fastpool import FastMaxPool2d

    swaps = [(parent, name, child) for parent in model.modules()
             for name, child in parent.named_children()
             if isinstance(child, FastMaxPool2d)]  # fmt: skip
    for parent, name, child in swaps:
        if child.padding != "same":
            raise SystemExit(f"bench_stem: {name} is not a 'same' pool; nothing to compare")
        setattr(parent, name, MaxPool2dSame(child.kernel_size, child.stride))
    return len(swaps)


def measure(data: Path | None, threads: list[int], rounds: int, warmup: int) -> dict[str, Any]:
    import copy

    import torch

    from paidvit.config import load_config
    from paidvit.data import ILLUM_TARGET_NAMES, build_loader, open_speedplus
    from paidvit.demo.calibrate import _train_dataset
    from paidvit.losses import PaidVitObjective
    from paidvit.models import build_model

    cfg = load_config(CONFIGS / "lab_cpu.yaml")
    info = machine_info(threads[0])
    with tempfile.TemporaryDirectory() as tmp:
        root = open_speedplus(_root(data, Path(tmp)))
        torch.manual_seed(0)
        fast = build_model(cfg.model, len(ILLUM_TARGET_NAMES)).train()
        slow = copy.deepcopy(fast)
        if _timm_pools(slow) == 0:
            raise SystemExit("bench_stem: the lab's backbone has no stem max pooling")
        dataset = _train_dataset(cfg, root, BATCH, fast.patch_size)
        loader = build_loader(dataset, batch_size=BATCH, shuffle=False, num_workers=0, seed=0)
        loader.set_epoch(0)
        batch = next(iter(loader))
    objective = PaidVitObjective(cfg.loss, cfg.model)
    optimizers = {id(m): torch.optim.AdamW(m.parameters(), lr=1e-5) for m in (fast, slow)}

    def step(model, n: int):
        def run() -> None:
            torch.set_num_threads(n)
            loss = objective(model, batch).total
            optimizers[id(model)].zero_grad(set_to_none=True)
            loss.backward()
            optimizers[id(model)].step()

        return run

    stem = fast.backbone.vit.patch_embed.backbone
    with torch.no_grad():
        act = stem.norm(stem.conv(batch.plain.image))
    act_grad = act.clone().requires_grad_()
    pools = {"timm": slow.backbone.vit.patch_embed.backbone.pool, "paidvit": stem.pool}

    def pool(module, grad: bool):
        def run() -> None:
            torch.set_num_threads(threads[0])
            if grad:
                module(act_grad).sum().backward()
            else:
                with torch.no_grad():
                    module(act)

        return run

    fns = {f"pool {name} {'fwd+bwd' if grad else 'no grad'}": pool(module, grad)
           for grad in (False, True) for name, module in pools.items()}  # fmt: skip
    pool_times = time_interleaved(fns, warmup=warmup, repeats=rounds)
    models = (("timm", slow), ("paidvit", fast))
    step_fns = {f"step {name} {n}": step(model, n) for n in threads for name, model in models}
    step_times = time_interleaved(step_fns, warmup=warmup, repeats=rounds)
    info["load_average_end"] = load_average()
    return {
        "machine": info,
        "rounds": rounds,
        "warmup": warmup,
        "activation": list(act.shape),
        "pool_ms": {k: 1000 * t.median_s for k, t in pool_times.items()},
        "step_ms": {k: 1000 * t.median_s for k, t in step_times.items()},
        "threads": threads,
    }


def markdown(result: dict[str, Any]) -> str:
    m, pool, step = result["machine"], result["pool_ms"], result["step_ms"]
    lines = [
        f"{result['rounds']} interleaved rounds after {result['warmup']} warm-up, on CPU "
        f"{m['cpu']} ({m['available_cores']} cores); {m['date_utc']}, torch {m['torch']}, "
        f"git {m['git']}, load average (1, 5, 15 min) {m['load_average_start']} at the start "
        f"and {m['load_average_end']} at the end.",
        "",
        f"| stem max pool, activation {' × '.join(map(str, result['activation']))}, "
        f"{result['threads'][0]} thread | timm (ms) | paidvit (ms) | speed-up |",
        "| --- | --- | --- | --- |",
    ]
    for mode in ("no grad", "fwd+bwd"):
        a, b = pool[f"pool timm {mode}"], pool[f"pool paidvit {mode}"]
        lines.append(f"| {mode} | {a:.1f} | {b:.1f} | ×{a / b:.2f} |")
    lines += ["", "| training step (batch 16, G3) | timm pool (ms) | paidvit pool (ms) "
              "| speed-up |", "| --- | --- | --- | --- |"]  # fmt: skip
    for n in result["threads"]:
        a, b = step[f"step timm {n}"], step[f"step paidvit {n}"]
        lines.append(
            f"| {n} torch thread{'s' if n > 1 else ''} | {a:.0f} | {b:.0f} | ×{a / b:.2f} |"
        )
    threads = " ".join(map(str, result["threads"]))
    lines += ["", f"Command: `python benchmarks/bench_stem.py --threads {threads} --rounds "
              f"{result['rounds']} --warmup {result['warmup']} --write-docs`"]  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, help="a SPEED+ root (default: a small generated one)")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--write-docs", action="store_true", help="update the docs section")
    parser.add_argument("--doc", type=Path, default=DOCS, help="default: docs/benchmarks.md")
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.warmup < 0 or min(args.threads) < 1:
        parser.error("need --rounds >= 1, --warmup >= 0 and --threads >= 1")
    logging.basicConfig(level=logging.WARNING)
    result = measure(args.data, args.threads, args.rounds, args.warmup)
    text = markdown(result)
    print(text)
    print(f"wrote {write_json(result, RESULTS_DIR, 'stem')}", file=sys.stderr)
    if args.write_docs:
        doc: Path = args.doc
        doc.write_text(replace_section(doc.read_text() if doc.exists() else "", "stem", text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
