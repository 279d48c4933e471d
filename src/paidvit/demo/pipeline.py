"""The demo and the lab, end to end: data → training → evaluation → report and summary.

::

    OUT/data/            the synthetic SPEED+-layout dataset (reused when unchanged)
    OUT/run/             the training run folder (checkpoints, metrics.jsonl, TensorBoard)
    OUT/eval/            metrics.json/.md, predictions.csv, report/index.html
    OUT/eval/two_pass/   the same tables for validation with the model's own boxes
    OUT/summary.json     results, chance baselines, learning curve, phase times
    OUT/summary.md       the same as Markdown
    OUT/paidvit-manifest.json, OUT/paidvit.lock   the folder is the demo's; one run at a time

Each phase resumes: an unchanged dataset is reused, an interrupted run continues from
its last checkpoint, a finished run is only evaluated again. The demo trains a fixed
number of steps (the same result on any machine); the lab turns a wall-clock budget
into a step count on its first start (:mod:`paidvit.demo.calibrate`).
"""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from ..config import Config, load_config
from ..errors import UserError
from ..files import FolderLock, Manifest, read_json, write_json, write_text
from ..files.lock import LOCK_NAME
from .budget import LabBudget
from .dataset import ensure_dataset
from .recipes import Recipe, recipe_for
from .runs import read_metrics, run_state, train_or_resume
from .summary import budget_curve, format_result, learning_curve

logger = logging.getLogger(__name__)

EVAL_DOMAINS: tuple[str, ...] = ("synthetic/validation", "lightbox", "sunlamp")
BASELINE_TRAIN_CROPS = 500
"""Training crops whose targets define the mean-target and random-draw baselines."""


@dataclass(frozen=True)
class RunOptions:
    """How to run a demo or lab (command-line options).

    Attributes:
        out: the output folder. device: ``auto``, ``cpu``, ``cuda`` or ``cuda:N``.
        config: a config file instead of the recipe's. overrides: ``key=value`` items.
        steps: optimizer steps instead of the recipe's (demo) or the budget's (lab).
        budget_s: the lab's training budget in seconds (default: the recipe's).
        workers: dataset generation processes. fresh: retrain from scratch.
        smoke: a seconds-long version on a tiny dataset and model (tests, CI).
        progress: progress bars. gradcam: Grad-CAM maps in the report.
    """

    out: Path
    device: str = "auto"
    config: str | None = None
    overrides: tuple[str, ...] = ()
    steps: int | None = None
    budget_s: float | None = None
    workers: int = 2
    fresh: bool = False
    smoke: bool = False
    progress: bool = True
    gradcam: bool = True


@dataclass
class RunResult:
    """What a demo or lab run produced (also written to ``OUT/summary.json``)."""

    recipe: Recipe
    cfg: Config
    model: dict[str, dict[str, float]]
    baselines: dict[str, dict[str, dict[str, float]]]
    two_pass: dict[str, dict[str, float]]
    records: list[dict[str, Any]]
    report: Path
    training: str
    seconds: dict[str, float] = field(default_factory=dict)
    budget: LabBudget | None = None
    """The lab's budget (learning-curve marks); None for the demo."""


SMOKE_OVERRIDES: tuple[str, ...] = (
    "model.backbone.img_size=64",
    "model.pose_head.hidden_dim=32",
    "model.mask_channels=16",
    "train.batch_size=4",
    "eval.batch_size=8",
    "data.num_workers=0",
    "train.warmup_epochs=0",
)
"""The smoke version: the recipe's config on a 64-px input, 4 images a batch."""


def smoke_recipe(recipe: Recipe) -> Recipe:
    """``recipe`` at a seconds-long scale: tiny dataset and model, 2 steps, 2 s budget."""
    dataset = replace(
        recipe.dataset, n_train=16, n_val=4, n_lightbox=4, n_sunlamp=4, size=(320, 200)
    )
    return replace(
        recipe,
        name=f"{recipe.name}-smoke",
        dataset=dataset,
        steps=2,
        budget_s=2.0,
        overrides=(*recipe.overrides, *SMOKE_OVERRIDES),
    )


def _device_type(device: str) -> str:
    from ..train.runtime import resolve_device

    return resolve_device(device).type


def select_recipe(kind: Literal["demo", "lab"], options: RunOptions) -> Recipe:
    """The recipe for ``options.device`` (GPU recipe on CUDA), smoke-sized on request."""
    recipe = recipe_for(kind, _device_type(options.device))
    return smoke_recipe(recipe) if options.smoke else recipe


def recipe_config(recipe: Recipe, options: RunOptions) -> Config:
    """The recipe's config with the options applied, on ``OUT/data`` (no run length yet)."""
    path = options.config or recipe.config_path()
    cfg = load_config(path, [*recipe.overrides, *options.overrides])
    cfg.data.root = str((options.out / "data").resolve())
    cfg.train.device = options.device
    return cfg


def build_config(recipe: Recipe, options: RunOptions, steps: int) -> Config:
    """:func:`recipe_config` training exactly ``steps`` steps, its EMA decay capped for
    that length (:func:`ema_decay_cap`)."""
    cfg = recipe_config(recipe, options)
    per_epoch = recipe.dataset.n_train // cfg.train.batch_size
    if per_epoch < 1:
        raise UserError(f"{recipe.name}: fewer training images than train.batch_size")
    cfg.train.max_steps = steps
    cfg.train.epochs = math.ceil(steps / per_epoch)
    cap = ema_decay_cap(steps)
    if cfg.train.ema and cfg.train.ema_decay > cap:
        logger.info("train.ema_decay %g → %.6g: the EMA of a %d-step run must forget its "
                    "random init", cfg.train.ema_decay, cap, steps)  # fmt: skip
        cfg.train.ema_decay = cap
    return cfg


EMA_HORIZON = 8.0
"""A run's EMA time constant is at most ``steps / EMA_HORIZON`` (:func:`ema_decay_cap`)."""


def ema_decay_cap(steps: int) -> float:
    """The largest EMA decay for a run of ``steps`` steps: ``1 − EMA_HORIZON / steps``.

    The random initialisation keeps a weight of ``decay**steps ≈ exp(−EMA_HORIZON)``
    (3e-4) in the final EMA weights; a lab decay meant for hours (0.998) would otherwise
    leave 20 % of the random init in an 800-step run's evaluated weights.
    """
    return max(0.0, 1.0 - EMA_HORIZON / max(steps, 1))


def _notes(recipe: Recipe, cfg: Config) -> dict[str, str]:
    """What the report and the screen say about the run."""
    tc, bb = cfg.train, cfg.model.backbone
    spec = recipe.dataset
    return {
        "recipe": recipe.name,
        "what it shows": recipe.claim,
        "pose distribution": spec.describe_poses(),
        "training budget": (
            f"{tc.max_steps} steps × {tc.batch_size} = {tc.max_steps * tc.batch_size} images "
            f"(≈{tc.max_steps * tc.batch_size / spec.n_train:.1f} epochs of {spec.n_train}), "
            f"{bb.name} at {bb.img_size} px, from random init, seed {tc.seed}"
        ),
        "data": f"synthetic {spec.size[0]}×{spec.size[1]}, seed {spec.seed}: train {spec.n_train}, "
        f"validation {spec.n_val}, lightbox {spec.n_lightbox}, sunlamp {spec.n_sunlamp}",
    }


OUT_FILES: tuple[str, ...] = ("summary.json", "summary.md", "lab_budget.json")
OUT_DIRS: tuple[str, ...] = ("data", "run", "eval")


def _claim_out(options: RunOptions, tool: str) -> FolderLock:
    """Lock OUT for this process and claim it (empty, already the demo's/lab's, or a demo
    folder of an older paidvit: nothing but its own names); ``--fresh`` deletes what
    training wrote in OUT/run, nothing else. Returns the held lock."""
    from ..train.run_dir import RunDir, clear_run_dir

    out = options.out
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: is a file, not a folder")
    lock = FolderLock(out, f"{tool} folder").acquire()
    try:
        legacy = set(os.listdir(out)) <= {*OUT_FILES, *OUT_DIRS, LOCK_NAME}
        manifest = Manifest.claim(out, tool, adopt=legacy, what=f"{tool} folder")
        manifest.add(OUT_FILES, dirs=OUT_DIRS)
        if options.fresh:
            clear_run_dir(RunDir(out / "run"))
    except BaseException:
        lock.release()
        raise
    return lock


def _finish(
    recipe: Recipe,
    cfg: Config,
    options: RunOptions,
    training: str,
    seconds: dict[str, float],
    budget: LabBudget | None = None,
) -> RunResult:
    """Evaluate the run, write the summary files, return the result."""
    from .evaluate import evaluate_run

    start = time.perf_counter()
    evaluation = evaluate_run(
        options.out / "run" / "checkpoints" / "last.pt",
        options.out / "data",
        options.out / "eval",
        EVAL_DOMAINS,
        notes=_notes(recipe, cfg),
        device=options.device,
        progress=options.progress,
        gradcam=options.gradcam,
        baseline_train_crops=BASELINE_TRAIN_CROPS,
    )
    seconds["evaluate"] = time.perf_counter() - start
    result = RunResult(
        recipe,
        cfg,
        evaluation.model,
        evaluation.baselines,
        evaluation.two_pass,
        read_metrics(options.out / "run"),
        evaluation.report.resolve(),
        training,
        seconds,
        budget,
    )
    write_summary(result, options.out)
    return result


def _data(recipe: Recipe, options: RunOptions, seconds: dict[str, float]) -> Path:
    start = time.perf_counter()
    root = ensure_dataset(
        options.out / "data", recipe.dataset, workers=options.workers, progress=options.progress
    )
    seconds["data"] = time.perf_counter() - start
    return root


def set_cpu_threads(cfg: Config) -> int:
    """On a CPU run, torch threads = ``train.cpu_threads``, or the cores the loader workers
    leave (at least 1); on CUDA nothing changes. Returns torch's thread count.

    On 2 cores with one loader worker, 1 torch thread trained the demo 15–20 % faster than
    2 on a busy machine (docs/demo.md); the lab times both
    (:func:`~paidvit.demo.calibrate.fastest_threads`).
    """
    import torch

    from ..train.runtime import cpu_threads

    if _device_type(cfg.train.device) == "cpu":
        torch.set_num_threads(cpu_threads(cfg.train.cpu_threads, cfg.data.num_workers))
    return torch.get_num_threads()


def _train(cfg: Config, options: RunOptions, seconds: dict[str, float]) -> str:
    logger.info("torch threads: %d", set_cpu_threads(cfg))
    start = time.perf_counter()
    training = train_or_resume(cfg, options.out / "run", progress=options.progress)
    seconds["train"] = time.perf_counter() - start
    return training


def run_demo(options: RunOptions) -> RunResult:
    """``paidvit demo``: the recipe's fixed number of steps, then evaluation and summary."""
    recipe = select_recipe("demo", options)
    with _claim_out(options, "demo"):
        seconds: dict[str, float] = {}
        cfg = build_config(recipe, options, options.steps or recipe.steps or 1)
        _data(recipe, options, seconds)
        training = _train(cfg, options, seconds)
        return _finish(recipe, cfg, options, training, seconds)


BUDGET_FILE = "lab_budget.json"
"""``OUT/lab_budget.json``: a lab run's budget, calibrated rate and steps (:class:`LabBudget`)."""


def _stored_budget(out: Path) -> LabBudget | None:
    path = out / BUDGET_FILE
    if not path.is_file():
        return None
    try:
        data = read_json(path, "lab budget")
        if data is None:  # a run started with --steps: no budget
            return None
        return LabBudget(float(data["budget_s"]), float(data["seconds_per_step"]),
                         int(data["steps"]))  # fmt: skip
    except (UserError, ValueError, KeyError, TypeError) as exc:
        logger.warning("%s: unreadable (%s); no learning-curve marks", path, exc)
        return None


def lab_config(recipe: Recipe, options: RunOptions) -> tuple[Config, LabBudget | None]:
    """A new lab run's config (steps from the budget, validation every 10 minutes of it)
    and its budget, or the stored ones of a started run (no budget with ``--steps``)."""
    from ..data import open_speedplus
    from .calibrate import fastest_threads, seconds_per_step

    run_dir = options.out / "run"
    if run_state(run_dir) != "new":
        if options.budget_s is not None or options.steps is not None or options.overrides:
            logger.warning(
                "%s: continuing the started run with its own config and budget; "
                "--budget/--steps/--set are ignored (pass --fresh to restart)",
                run_dir,
            )
        cfg = load_config(run_dir / "config.yaml")
        cfg.data.root = str((options.out / "data").resolve())
        return cfg, _stored_budget(options.out)
    if options.steps is not None:
        write_json(options.out / BUDGET_FILE, None)  # no budget (replaces an older run's)
        return build_config(recipe, options, options.steps), None
    probe = recipe_config(recipe, options)  # times a few steps of the run's config
    root = open_speedplus(options.out / "data")
    threads = None
    if _device_type(probe.train.device) == "cpu":  # the faster thread count, kept in the config
        threads, per_step = fastest_threads(probe, root)
    else:
        per_step = seconds_per_step(probe, root)
    budget = LabBudget.from_rate(options.budget_s or recipe.budget_s or 3600.0, per_step)
    logger.info("lab budget %.0f s at %.3f s/step: %d steps", budget.budget_s, per_step,
                budget.steps)  # fmt: skip
    cfg = build_config(recipe, options, budget.steps)
    cfg.train.val_every_steps = budget.val_every_steps
    if threads is not None:
        cfg.train.cpu_threads = threads
    write_json(options.out / BUDGET_FILE, budget.to_dict())
    return cfg, budget


def run_lab(options: RunOptions) -> RunResult:
    """``paidvit lab``: train for a wall-clock budget (resumable), then evaluate."""
    recipe = select_recipe("lab", options)
    with _claim_out(options, "lab"):
        seconds: dict[str, float] = {}
        _data(recipe, options, seconds)
        cfg, budget = lab_config(recipe, options)
        training = _train(cfg, options, seconds)
        return _finish(recipe, cfg, options, training, seconds, budget)


def result_dict(result: RunResult) -> dict[str, Any]:
    """The JSON form of a result (``OUT/summary.json``)."""
    curve = learning_curve(result.records)
    return {
        "recipe": result.recipe.name,
        "notes": _notes(result.recipe, result.cfg),
        "dataset": result.recipe.dataset.to_dict(),
        "training": result.training,
        "model": result.model,
        "baselines": result.baselines,
        "two_pass": result.two_pass,
        "learning_curve": {
            k: None if v is None else [{"step": p.step, "value": p.value} for p in v]
            for k, v in (
                ("loss", curve.loss),
                ("val_E_R_deg_median", curve.val_E_R_deg),
                ("val_e_t_median", curve.val_e_t),
            )
        },
        "budget": None
        if result.budget is None
        else {
            **result.budget.to_dict(),
            "curve": [vars(m) for m in budget_curve(result.records, result.budget)],
        },
        "report": str(result.report),
        "seconds": {k: round(v, 1) for k, v in result.seconds.items()},
    }


def write_summary(result: RunResult, out: Path) -> list[Path]:
    """``OUT/summary.json`` and ``OUT/summary.md``."""
    paths = [out / "summary.json", out / "summary.md"]
    write_json(paths[0], result_dict(result))
    write_text(paths[1], format_result(result, markdown=True) + "\n")
    return paths
