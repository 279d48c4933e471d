"""The cumulative ablation: train and evaluate each stage under one protocol, then tabulate.

Each config (e.g. ``configs/g0.yaml`` … ``configs/g3.yaml``) is a stage. With
``--runs`` the stages' finished run folders are reused: their stored config must match
the stage's config (with the same ``--set`` overrides) on every key that defines the
protocol, or the run is refused naming the first differing key. Without ``--runs`` each
stage is trained into ``OUT/runs/<stage>`` through :func:`paidvit.train.train` (an
existing run there is resumed). Each stage's checkpoint is then evaluated into
``OUT/<stage>/`` (an evaluation of the same checkpoint file already there is reused),
and the table of the paper's form is written::

    OUT/ablation.json, OUT/ablation.md

| stage | adds | lightbox E_R (°) | lightbox E_t (m) | sunlamp E_R (°) | sunlamp E_t (m) |

with domain means, every stage with the same box source (``--boxes``, default ``truth``:
oracle boxes from the labels, the one source G0 without a mask head has), stated above
the table and in ``ablation.json`` (which also holds every stage's full table).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..config import Config, config_from_dict, config_to_dict, flatten_tree, load_config
from ..errors import UserError
from ..files import write_json, write_text
from .boxes import DESCRIPTIONS, TRUTH
from .evaluation import EvalOptions, checkpoint_identity, evaluate_checkpoint
from .tables import markdown_table, read_table

logger = logging.getLogger(__name__)

NOT_PROTOCOL_KEYS: tuple[str, ...] = (
    "data.root",
    "data.num_workers",
    "data.cache",
    "data.skip_bad",
    "model.backbone.weights",
    "train.device",
    "train.compile",
    "train.log_every_steps",
    "train.ckpt_every_steps",
    "train.val_every_epochs",
    "train.deterministic",
    "eval",
)
"""Dotted keys (or sections) that may differ between a reused run and its stage config."""
TABLE_DOMAINS: tuple[str, ...] = ("lightbox", "sunlamp")


@dataclass
class AblationOptions:
    """Stages, reused runs, overrides and the evaluation options shared by every stage."""

    configs: Sequence[str]
    runs: Sequence[str] | None = None
    overrides: Sequence[str] = ()
    domains: Sequence[str] = TABLE_DOMAINS
    checkpoint_name: str = "last"
    eval: EvalOptions = field(default_factory=EvalOptions)


@dataclass
class AblationResult:
    table: dict[str, Any]
    markdown: str
    paths: list[Path]


def stage_name(config_path: str | Path) -> str:
    """``configs/g2.yaml`` → ``G2`` (the file stem, upper-cased)."""
    return Path(config_path).stem.upper()


def stage_description(config_path: str | Path) -> str:
    """The first comment line of the YAML file, without its ``# G2:`` prefix."""
    for line in Path(config_path).read_text().splitlines():
        if line.startswith("#"):
            text = line.lstrip("#").strip()
            return text.split(":", 1)[1].strip() if ":" in text[:12] else text
        if line.strip():
            break
    return ""


def protocol_difference(run_cfg: Config, stage_cfg: Config) -> str | None:
    """The first protocol key on which two configs differ, as a message; None if they agree."""
    run, stage = flatten_tree(config_to_dict(run_cfg)), flatten_tree(config_to_dict(stage_cfg))
    for key in sorted(set(run) | set(stage)):
        if any(key == k or key.startswith(f"{k}.") for k in NOT_PROTOCOL_KEYS):
            continue
        if run.get(key) != stage.get(key):
            return f"config key '{key}' is {run.get(key)!r} in the run but {stage.get(key)!r}"
    return None


def _checkpoint(run_dir: Path, name: str) -> Path:
    path = run_dir / "checkpoints" / f"{name}.pt"
    if not path.is_file():
        raise UserError(f"{run_dir}: no checkpoints/{name}.pt (is the run finished?)")
    return path


def _reused_run(run_dir: Path, config: str, stage_cfg: Config, name: str) -> Path:
    from ..train import load_checkpoint

    ckpt_path = _checkpoint(run_dir, name)
    run_cfg = config_from_dict(load_checkpoint(ckpt_path)["config"], f"{ckpt_path}: stored config")
    difference = protocol_difference(run_cfg, stage_cfg)
    if difference:
        raise UserError(f"{run_dir}: not the protocol of {config}: {difference} (with --set)")
    return ckpt_path


def _trained_run(run_dir: Path, stage_cfg: Config, name: str) -> Path:
    from ..train import train

    resume = (run_dir / "checkpoints" / "last.pt").is_file()
    logger.info("%s %s", "resuming" if resume else "training", run_dir)
    result = train(stage_cfg, run_dir, resume=resume)
    if result.interrupted:
        raise UserError(f"{run_dir}: training was interrupted; run the same command to go on")
    return _checkpoint(run_dir, name)


def _stage_table(ckpt: Path, data_root: str, eval_dir: Path, options: EvalOptions):
    """The stage's metrics table: reused when ``eval_dir`` already evaluated this checkpoint
    with the box source asked for."""
    existing = eval_dir / "metrics.json"
    if existing.is_file():
        try:
            table = read_table(existing)
        except UserError:  # an older or broken file: evaluate again
            table = {}
        same = table.get("meta", {}).get("checkpoint_id") == checkpoint_identity(ckpt)
        if same and all(b in table.get("sources", {}) for b in options.boxes or (TRUTH,)):
            logger.info("reusing the evaluation in %s", eval_dir)
            return table, [existing]
    result = evaluate_checkpoint(ckpt, data_root, eval_dir, options)
    return result.table, result.paths


def ablation_markdown(table: dict[str, Any]) -> str:
    """The paper's table: one row per stage, E_R (°) and E_t (m) means on lightbox and
    sunlamp, after a line stating the box source."""
    box = table.get("box_source", TRUTH)
    header = ["stage", "adds"]
    for d in TABLE_DOMAINS:
        header += [f"{d} E_R (°)", f"{d} E_t (m)"]
    rows = []
    for stage in table["stages"]:
        row = [stage["stage"], stage["description"]]
        for d in TABLE_DOMAINS:
            found = stage["metrics"]["domains"].get(d, {}).get(box)
            row += (
                [f"{found['E_R_deg']['mean']:.3f}", f"{found['E_t_m']['mean']:.4f}"]
                if found
                else ["–", "–"]
            )
        rows.append(row)
    words = table.get("box_words") or DESCRIPTIONS.get(box, box)
    note = f"Box source of every stage: {box}, {words}. Domain means."
    return note + "\n\n" + markdown_table(header, rows) + "\n"


def run_ablation(data_root: str, out_dir: str | Path, options: AblationOptions) -> AblationResult:
    """Train (or reuse) and evaluate every stage; write ``ablation.json`` and ``ablation.md``."""
    if options.runs is not None and len(options.runs) != len(options.configs):
        raise UserError(
            f"--runs names {len(options.runs)} folders for "
            f"{len(options.configs)} --configs; give one per config"
        )
    out_dir = Path(out_dir)
    boxes = list(options.eval.boxes or (TRUTH,))
    if len(boxes) != 1:
        raise UserError(f"ablate compares the stages with one box source, got {boxes}")
    overrides = [*options.overrides, f"data.root={data_root}"]
    stages, paths = [], []
    for i, config in enumerate(options.configs):
        stage_cfg = load_config(config, overrides)
        name = stage_name(config)
        if options.runs is not None:
            ckpt = _reused_run(Path(options.runs[i]), config, stage_cfg, options.checkpoint_name)
        else:
            ckpt = _trained_run(out_dir / "runs" / name.lower(), stage_cfg, options.checkpoint_name)
        eval_options = replace(options.eval, domains=options.domains, boxes=boxes)
        try:
            metrics, written = _stage_table(ckpt, data_root, out_dir / name.lower(), eval_options)
        except UserError as exc:
            raise UserError(f"{name} ({config}): {exc}") from None
        paths += written
        stages.append(
            {
                "stage": name,
                "config": str(config),
                "description": stage_description(config),
                "checkpoint": str(ckpt),
                "metrics": metrics,
            }
        )
    words = stages[-1]["metrics"]["sources"].get(boxes[0]) if stages else None
    table = {"box_source": boxes[0], "box_words": words, "stages": stages}
    # each stage: stage, config, description, checkpoint, metrics
    markdown = ablation_markdown(table)
    write_json(out_dir / "ablation.json", table, indent=2)
    write_text(out_dir / "ablation.md", markdown)
    return AblationResult(
        table, markdown, [*paths, out_dir / "ablation.json", out_dir / "ablation.md"]
    )
