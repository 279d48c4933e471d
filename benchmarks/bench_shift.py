"""Accuracy under illumination shift: G0 and G3 trained with one identical budget on the
synthetic domain, evaluated on the synthetic validation, lightbox-like and sunlamp-like
domains of the synthetic lab.

::

    python benchmarks/bench_shift.py --out /tmp/shift [--seeds 0 1] [--steps N]
        [--stages g0 g3] [--poses uniform|corridor] [--cone-deg D] [--roll-deg D]
        [--train-images N] [--device auto] [--write-docs] [--tiny]

Every stage shares everything but the stage switches: the recipe's backbone, input size,
batch, schedule, EMA, dataset (one generated set), number of optimizer steps (so the same
images and epochs) and seeds. The recipe is the lab's (full SO(3)); with
``--poses corridor`` it is the demo's config on the demo's approach corridor, with the
lab's larger evaluation splits (``--cone-deg``/``--roll-deg``: another corridor). G0 is
the recipe's config with the keys on which ``configs/g0.yaml`` and ``configs/g3.yaml``
differ set to G0's values; ``g0-noaug`` is G0 without photometric augmentation
(``augment.enabled=false``; crop jitter stays), the baseline of
``benchmarks/bench_gap.py``. Each run is a
resumable run folder (``OUT/runs/<stage>-seed<s>``): re-running the command continues
the unfinished runs and re-evaluates the finished ones. After every run the results so
far go to ``OUT/shift.json`` and, with ``--write-docs``, to the "Accuracy under
illumination shift" section of ``docs/benchmarks.md`` (pending runs listed as such).

``--rerender-hil`` re-renders the lightbox and sunlamp splits of ``OUT/data`` with the
current generator (same seed and poses; the synthetic training and validation images,
and so the trained runs, stay): after a change to the HIL domains, the same runs are
evaluated on the new images. ``--finished-only`` trains nothing: it evaluates the
finished runs and lists the others (unfinished or never started) as pending, so the
tables can be written while other runs still train. ``--tiny`` is the CI smoke setting:
the demo's smoke dataset and model, 2 steps.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from common import REPO_ROOT, machine_info, replace_section

logger = logging.getLogger("benchmarks.shift")

STAGES: tuple[str, ...] = ("g0", "g3")
"""The default stages: the illumination-shift study."""
STAGE_LABELS: dict[str, str] = {"g0-noaug": "G0 no-aug", "g0": "G0", "g3": "G3"}
NO_PHOTOMETRIC_AUGMENTATION = ("augment.enabled=false",)
DOMAINS: tuple[str, ...] = ("synthetic/validation", "lightbox", "sunlamp")
DEFAULT_STEPS = {"cpu": 300, "cuda": 20000}
"""Optimizer steps per run by device type (CPU: a background hour on 2 cores)."""
DOC = REPO_ROOT / "docs" / "benchmarks.md"
SECTION = "shift"


def _yaml_value(value: Any) -> str:
    import yaml

    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("\n...")


def stage_switches(stage: str) -> tuple[str, ...]:
    """``key=value`` overrides turning a G3-family config into ``stage`` (``g0`` … ``g3``,
    or ``g0-noaug``).

    The keys on which ``configs/<stage>.yaml`` and ``configs/g3.yaml`` differ, at the
    stage's values (empty for ``g3``); ``g0-noaug`` adds ``augment.enabled=false``.
    """
    from paidvit.config import load_config
    from paidvit.demo.runs import flat_config

    if stage == "g0-noaug":
        return (*stage_switches("g0"), *NO_PHOTOMETRIC_AUGMENTATION)
    target = flat_config(load_config(REPO_ROOT / "configs" / f"{stage}.yaml"))
    g3 = flat_config(load_config(REPO_ROOT / "configs" / "g3.yaml"))
    return tuple(f"{k}={_yaml_value(v)}" for k, v in sorted(target.items()) if g3.get(k) != v)


def _row(stage: str, seed: int, table: dict[str, Any], seconds: float | None) -> dict[str, Any]:
    from paidvit.eval.tables import protocol_terms

    domains = {}
    for name, by_source in table["domains"].items():
        row = by_source["truth"]  # G0 has no mask head: both stages on oracle boxes
        domains[name] = {
            "E_R_deg_mean": row["E_R_deg"]["mean"],
            "E_R_deg_median": row["E_R_deg"]["median"],
            "E_t_m_mean": row["E_t_m"]["mean"],
            "E_t_m_median": row["E_t_m"]["median"],
            "e_t_median": protocol_terms(row)["S_t"]["median"],
            "score": protocol_terms(row)["S_pose"]["mean"],
            "count": row["count"],
        }
    return {
        "stage": STAGE_LABELS[stage],
        "seed": seed,
        "train_seconds": None if seconds is None else round(seconds, 1),
        "domains": domains,
    }


def run_one(recipe, out: Path, stage: str, seed: int, steps: int, device: str) -> dict[str, Any]:
    """Train (or resume, or reuse) one stage and seed, evaluate it; its result row."""
    from paidvit.demo.pipeline import RunOptions, build_config
    from paidvit.demo.runs import train_or_resume
    from paidvit.eval.evaluation import EvalOptions, evaluate_checkpoint

    name = f"{stage}-seed{seed}"
    options = RunOptions(
        out=out, device=device, overrides=(*stage_switches(stage), f"train.seed={seed}")
    )
    cfg = build_config(recipe, options, steps)
    start = time.perf_counter()
    done = train_or_resume(cfg, out / "runs" / name)
    seconds = None if done == "reused" else time.perf_counter() - start
    evaluation = evaluate_checkpoint(
        out / "runs" / name / "checkpoints" / "last.pt",
        out / "data",
        out / "eval" / name,
        EvalOptions(
            domains=list(DOMAINS), device=device, report=False, progress=False, boxes=["truth"]
        ),
    )
    return _row(stage, seed, evaluation.table, seconds)


def chance_row(out: Path, run_name: str, device: str) -> dict[str, Any]:
    """The mean-target chance baseline per domain (``paidvit.demo.baselines``).

    The training-mean pose-head output on the same test crops as the runs, through the
    run ``run_name``'s recovery (its rotation target): what a model that learned nothing
    from the pixels scores — the *predict-the-mean plateau*.
    """
    from paidvit.data import open_speedplus
    from paidvit.demo.evaluate import domain_baselines
    from paidvit.demo.pipeline import BASELINE_TRAIN_CROPS
    from paidvit.train import load_model_from_checkpoint
    from paidvit.train.runtime import resolve_device

    checkpoint = out / "runs" / run_name / "checkpoints" / "last.pt"
    model, cfg, _ = load_model_from_checkpoint(checkpoint, device=resolve_device(device))
    root = open_speedplus(out / "data")
    baselines = domain_baselines(model, cfg, root, DOMAINS, BASELINE_TRAIN_CROPS, cfg.train.seed)
    keys = ("E_R_deg_mean", "E_R_deg_median", "E_t_m_mean", "E_t_m_median", "e_t_median", "count")
    return {
        domain: {**{k: named["mean target"][k] for k in keys},
                 "score": named["mean target"]["score_mean"]}
        for domain, named in baselines.items()
    }  # fmt: skip


def seed_statistics(rows: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """Per stage and domain: mean and sample standard deviation over the seeds done.

    ``{stage: {domain: {"seeds", "E_R_deg_median_mean", "E_R_deg_median_sd",
    "E_t_m_mean_mean", "E_t_m_mean_sd", "score_mean", "score_sd"}}}``; the SD is 0 for
    one seed.
    """
    import statistics

    def mean_sd(values: list[float]) -> tuple[float, float]:
        sd = statistics.stdev(values) if len(values) > 1 else 0.0
        return statistics.fmean(values), sd

    out: dict[str, dict[str, dict[str, float]]] = {}
    for stage in dict.fromkeys(r["stage"] for r in rows):
        done = [r for r in rows if r["stage"] == stage]
        out[stage] = {}
        for domain in DOMAINS:
            stats: dict[str, float] = {"seeds": len(done)}
            for key in ("E_R_deg_median", "E_t_m_mean", "score"):
                stats[f"{key}_mean"], stats[f"{key}_sd"] = mean_sd(
                    [r["domains"][domain][key] for r in done]
                )
            out[stage][domain] = stats
    return out


def budget_line(recipe, cfg, steps: int) -> str:
    """The identical budget of every run, in words."""
    bb, tc, spec = cfg.model.backbone, cfg.train, recipe.dataset
    return (
        f"{steps} optimizer steps × batch {tc.batch_size} = {steps * tc.batch_size} images "
        f"(≈{steps * tc.batch_size / spec.n_train:.1f} epochs of {spec.n_train} synthetic "
        f"{spec.size[0]}×{spec.size[1]} images), {bb.name} at {bb.img_size} px from random "
        f"init, base LR {tc.base_lr:g}, EMA {tc.ema_decay:g}, poses: {spec.describe_poses()}"
    )


def training_seconds(rows: list[dict[str, Any]]) -> str:
    """``"G0-seed0 1489 s, …"``; "not recorded" for a reused run whose time was lost."""
    return ", ".join(
        f"{r['stage']}-seed{r['seed']} "
        + ("not recorded" if r["train_seconds"] is None else f"{r['train_seconds']:.0f} s")
        for r in rows
    )


def markdown(result: dict[str, Any]) -> str:
    """The docs section body: budget, machine, the per-domain table, pending runs."""
    head = [
        "stage",
        "seed",
        *(
            f"{d.split('/')[-1]} {m}"
            for d in DOMAINS
            for m in ("E_R mean/median (°)", "E_t mean (m)", "score")
        ),
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]

    def cells(domains: dict[str, Any]) -> list[str]:
        out = []
        for d in DOMAINS:
            r = domains[d]
            out += [
                f"{r['E_R_deg_mean']:.1f} / {r['E_R_deg_median']:.1f}",
                f"{r['E_t_m_mean']:.3f}",
                f"{r['score']:.3f}",
            ]
        return out

    for row in result["rows"]:
        lines.append(
            "| " + " | ".join([row["stage"], str(row["seed"]), *cells(row["domains"])]) + " |"
        )
    if result.get("chance"):
        lines.append("| chance: mean target | – | " + " | ".join(cells(result["chance"])) + " |")
    stats = seed_statistics(result["rows"])
    summary = []
    if stats:
        summary_head = [
            "stage",
            "seeds",
            *(f"{d.split('/')[-1]} median E_R (°) / E_t mean (m) / score" for d in DOMAINS),
        ]
        summary = [
            "Mean ± SD over the seeds done (per seed: the domain's median E_R, mean E_t, score):",
            "",
            "| " + " | ".join(summary_head) + " |",
            "|" + " --- |" * len(summary_head),
        ]
        for stage, by_domain in stats.items():
            row_cells = [stage, str(by_domain[DOMAINS[0]]["seeds"])]
            for d in DOMAINS:
                s = by_domain[d]
                row_cells.append(
                    f"{s['E_R_deg_median_mean']:.1f} ± {s['E_R_deg_median_sd']:.1f} / "
                    f"{s['E_t_m_mean_mean']:.3f} ± {s['E_t_m_mean_sd']:.3f} / "
                    f"{s['score_mean']:.3f} ± {s['score_sd']:.3f}"
                )
            summary.append("| " + " | ".join(row_cells) + " |")
        summary.append("")
    m = result["machine"]
    text = [
        f"Budget of every run: {result['budget']}.",
        "",
        *lines,
        "",
        *summary,
        f"Runs done: {len(result['rows'])} of {len(result['planned'])}"
        + (f"; pending: {', '.join(result['pending'])}" if result["pending"] else "")
        + ".",
        f"Machine: {m['cpu']} ({m['available_cores']} cores), CUDA: {m['cuda'] or 'none'}, "
        f"torch {m['torch']}, git {m['git']}; {m['date_utc']}; load average at the start "
        f"{m['load_average_start']}. Training seconds per run: {training_seconds(result['rows'])}",
        f"Command: `{result['command']}`",
    ]
    return "\n".join(text)


def write_docs(result: dict[str, Any], doc: Path = DOC) -> None:
    doc.write_text(
        replace_section(doc.read_text() if doc.is_file() else "", SECTION, markdown(result))
    )


def shift_recipe(args: argparse.Namespace, device_type: str):
    """The recipe of the options (the lab's, or the demo's corridor with ``--poses corridor``)."""
    from paidvit.demo.pipeline import smoke_recipe
    from paidvit.demo.recipes import recipe_for

    recipe = recipe_for("lab", device_type)
    if args.poses == "corridor":  # the demo's approach corridor, model and objective
        demo = recipe_for("demo", device_type)
        corridor = dict(
            poses="corridor",
            cone_deg=demo.dataset.cone_deg if args.cone_deg is None else args.cone_deg,
            roll_deg=demo.dataset.roll_deg if args.roll_deg is None else args.roll_deg,
        )
        recipe = replace(recipe, config=demo.config, dataset=replace(recipe.dataset, **corridor))
    if args.train_images is not None:
        recipe = replace(recipe, dataset=replace(recipe.dataset, n_train=args.train_images))
    return smoke_recipe(recipe) if args.tiny else recipe


def rerender_hil(root: Path, spec, workers: int) -> None:
    """Replace the lightbox and sunlamp splits of ``root`` by the current generator's."""
    import shutil
    import tempfile

    from paidvit.synth import generate_dataset

    with tempfile.TemporaryDirectory(dir=root.parent) as tmp:
        fresh = Path(tmp) / "data"
        generate_dataset(
            fresh, n_train=0, n_val=0, n_lightbox=spec.n_lightbox, n_sunlamp=spec.n_sunlamp,
            size=spec.size, seed=spec.seed, workers=workers, progress=False,
            pose_sampler=spec.pose_sampler(),
        )  # fmt: skip
        for domain in ("lightbox", "sunlamp"):
            shutil.rmtree(root / domain)
            shutil.move(fresh / domain, root / domain)
    logger.info("re-rendered lightbox and sunlamp in %s", root)


def _previous_seconds(out: Path) -> dict[str, float]:
    """``{"G0-seed0": 1489.0, ...}``: the training time of every run an earlier command
    trained, kept in ``OUT/shift.json`` across commands that run other stages or seeds."""
    path = out / "shift.json"
    if not path.is_file():
        return {}
    data = json.loads(path.read_text())
    times = dict(data.get("train_seconds", {}))
    for r in data.get("rows", []):
        if r.get("train_seconds") is not None:
            times.setdefault(f"{r['stage']}-seed{r['seed']}", r["train_seconds"])
    return times


def run(args: argparse.Namespace, report=None) -> dict[str, Any]:
    """Every stage × seed in turn, the results written after each one.

    ``report(result)`` runs after every run (default: with ``--write-docs``, the "shift"
    section of ``--doc``).
    """
    import sys

    from paidvit.demo.dataset import ensure_dataset
    from paidvit.demo.pipeline import RunOptions, build_config
    from paidvit.demo.runs import run_state
    from paidvit.train.runtime import resolve_device

    device_type = resolve_device(args.device).type
    recipe = shift_recipe(args, device_type)
    steps = args.steps or recipe.steps if args.tiny else args.steps or DEFAULT_STEPS[device_type]
    out = Path(args.out)
    ensure_dataset(out / "data", recipe.dataset, workers=args.workers, progress=False)
    if args.rerender_hil:
        rerender_hil(out / "data", recipe.dataset, args.workers)
    cfg = build_config(recipe, RunOptions(out=out, device=args.device), steps)
    planned = [(stage, seed) for seed in args.seeds for stage in args.stages]
    chance_stage = "g3" if "g3" in args.stages else args.stages[0]
    previous = _previous_seconds(out)
    result = {
        "budget": budget_line(recipe, cfg, steps),
        "machine": machine_info(1),
        "command": " ".join(["python", *sys.argv]),
        "rows": [],
        "planned": [f"{STAGE_LABELS[s]}-seed{n}" for s, n in planned],
    }
    result["pending"] = list(result["planned"])
    result["train_seconds"] = dict(previous)
    for stage, seed in planned:
        if args.finished_only and run_state(out / "runs" / f"{stage}-seed{seed}") != "finished":
            continue  # stays pending
        row = run_one(recipe, out, stage, seed, steps, args.device)
        key = f"{row['stage']}-seed{seed}"
        if row["train_seconds"] is None:  # reused: the time of the run that trained it
            row["train_seconds"] = previous.get(key)
        else:
            result["train_seconds"][key] = row["train_seconds"]
        result["rows"].append(row)
        result["pending"].remove(f"{row['stage']}-seed{seed}")
        if "chance" not in result and stage == chance_stage:  # G3's rotation target if run
            result["chance"] = chance_row(out, f"{stage}-seed{seed}", args.device)
        (out / "shift.json").write_text(json.dumps(result, indent=1) + "\n")
        if report is not None:
            report(result)
        elif args.write_docs:
            write_docs(result, Path(args.doc))
        logger.info("%s-seed%d done: %s", stage, seed, json.dumps(row["domains"]))
    return result


def arguments(description: str, stages: tuple[str, ...] = STAGES) -> argparse.ArgumentParser:
    """The options of this script (shared with ``bench_gap.py``)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", required=True, help="output folder (data, runs, results)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="training seeds")
    parser.add_argument(
        "--stages", nargs="+", choices=tuple(STAGE_LABELS), default=list(stages),
        help=f"stages to train (default {' '.join(stages)})",
    )  # fmt: skip
    parser.add_argument(
        "--steps", type=int, default=None, help=f"optimizer steps per run (default {DEFAULT_STEPS})"
    )
    parser.add_argument(
        "--poses",
        choices=("uniform", "corridor"),
        default=None,
        help="pose distribution: the lab's full SO(3) (default) or the CPU demo's "
        "approach corridor",
    )
    parser.add_argument(
        "--cone-deg", type=float, default=None,
        help="corridor attitude cone half-angle, degrees (default: the demo's)",
    )  # fmt: skip
    parser.add_argument(
        "--roll-deg", type=float, default=None,
        help="corridor roll range ± about the line of sight, degrees (default: the demo's)",
    )  # fmt: skip
    parser.add_argument(
        "--train-images",
        type=int,
        default=None,
        help="training images to generate (default: the lab recipe's)",
    )
    parser.add_argument("--device", default="auto")
    parser.add_argument("--workers", type=int, default=2, help="dataset generation processes")
    parser.add_argument(
        "--write-docs",
        action="store_true",
        help="update the section of docs/benchmarks.md after every run",
    )
    parser.add_argument("--doc", default=str(DOC), help="the Markdown file --write-docs updates")
    parser.add_argument(
        "--rerender-hil", action="store_true",
        help="re-render lightbox and sunlamp with the current generator (runs stay)",
    )  # fmt: skip
    parser.add_argument(
        "--finished-only", action="store_true",
        help="train nothing: evaluate the finished runs, list the others as pending",
    )  # fmt: skip
    parser.add_argument("--tiny", action="store_true", help="CI smoke setting (seconds)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = arguments(__doc__.split("::")[0].strip()).parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    run(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
