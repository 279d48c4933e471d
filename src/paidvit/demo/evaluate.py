"""Evaluate a demo or lab run: ``paidvit evaluate``'s tables and report, plus chance baselines.

The model is scored by :func:`paidvit.eval.evaluation.evaluate_checkpoint` (EMA
weights, ground-truth boxes, the official protocol per domain); the chance baselines
(:mod:`paidvit.demo.baselines`) are scored on exactly the same crops; the HTML report
carries the recipe, the pose distribution and the baselines in its metadata table.
The detector-free pipeline is scored too, on validation (:func:`two_pass_summary`): the
box from the model's own mask head on the whole image, then the pose on the crop
around it (``paidvit evaluate --boxes mask``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..data import open_speedplus
from .baselines import chance_baselines, crop_targets

Summary = dict[str, float]


@dataclass
class RunEvaluation:
    """Per domain: the model's score summary and each baseline's; the two-pass summary
    (:func:`two_pass_summary`) of its domain; the report's path."""

    model: dict[str, Summary]
    baselines: dict[str, dict[str, Summary]]
    two_pass: dict[str, Summary]
    report: Path
    paths: list[Path]


def domain_baselines(
    model, cfg, root, domains: Sequence[str], train_crops: int, seed: int
) -> dict[str, dict[str, Summary]]:
    """Chance baselines of every domain, from ``train_crops`` training crops' targets."""
    from ..data.speedplus import canonical_split
    from ..eval.runner import eval_dataset

    train_records = root.split(canonical_split(cfg.data.train_split))
    train = crop_targets(eval_dataset(model, cfg, train_records, root), train_crops, seed)
    out = {}
    for domain in domains:
        test = crop_targets(eval_dataset(model, cfg, root.split(domain), root))
        out[domain] = chance_baselines(
            train,
            test,
            domain,
            rotation_target=model.rotation_target,
            depth_ref_m=model.depth_ref_m,
            seed=seed,
        )
    return out


def two_pass_summary(
    checkpoint: Path, data_root: Path, out_dir: Path, domain: str, *, device: str, progress: bool
) -> tuple[Summary, list[Path]]:
    """The two-pass pipeline on ``domain``: pass 1 finds the box with the model's own mask
    head on the whole image, pass 2 predicts the pose on the test crop around it.

    Returns the score summary plus ``box_iou_median`` / ``box_iou_mean`` (IoU with the
    ground-truth keypoint box; a missed target scores the whole image's box) and the files
    written to ``out_dir`` (``metrics.json``, ``predictions.csv``).
    """
    from ..eval.evaluation import EvalOptions, evaluate_checkpoint

    options = EvalOptions(
        domains=[domain], device=device, report=False, progress=progress, boxes=["mask"]
    )
    evaluation = evaluate_checkpoint(checkpoint, data_root, out_dir, options)
    pred = evaluation.predictions[0]
    summary = pred.scores().summary()
    iou = np.asarray(pred.box_iou, dtype=np.float64)
    summary.update(box_iou_median=float(np.median(iou)), box_iou_mean=float(np.mean(iou)))
    return summary, evaluation.paths


def _two_pass_meta(two_pass: Mapping[str, Summary]) -> dict[str, str]:
    return {
        f"two-pass (own boxes), {domain}": (
            f"median box IoU {s['box_iou_median']:.3f}, median E_R {s['E_R_deg_median']:.1f}°, "
            f"median e_t {s['e_t_median']:.4f}, score {s['score_mean']:.3f}"
        )
        for domain, s in two_pass.items()
    }


def _baseline_meta(baselines: Mapping[str, Mapping[str, Summary]]) -> dict[str, str]:
    meta = {}
    for domain, named in baselines.items():
        for name, s in named.items():
            meta[f"chance ({name}), {domain}"] = (
                f"median E_R {s['E_R_deg_median']:.1f}°, median e_t {s['e_t_median']:.4f}, "
                f"score {s['score_mean']:.3f}"
            )
    return meta


def evaluate_run(
    checkpoint: Path,
    data_root: Path,
    out_dir: Path,
    domains: Sequence[str],
    *,
    notes: Mapping[str, Any],
    device: str,
    progress: bool,
    gradcam: bool,
    baseline_train_crops: int = 500,
    two_pass_domain: str = "synthetic/validation",
) -> RunEvaluation:
    """Evaluate ``checkpoint`` on ``domains`` and the two-pass pipeline on
    ``two_pass_domain`` (in ``out_dir/two_pass``); the report's metadata gets ``notes``,
    the baselines and the two-pass result."""
    from ..eval.evaluation import EvalOptions, evaluate_checkpoint, write_report
    from ..train import load_model_from_checkpoint
    from ..train.runtime import resolve_device

    options = EvalOptions(  # oracle boxes: the demo's tables compare with chance baselines
        domains=list(domains), device=device, report=False, gradcam=gradcam, progress=progress,
        boxes=["truth"],
    )  # fmt: skip
    evaluation = evaluate_checkpoint(checkpoint, data_root, out_dir, options)
    model, cfg, _ = load_model_from_checkpoint(checkpoint, device=resolve_device(device))
    root = open_speedplus(data_root)
    baselines = domain_baselines(model, cfg, root, domains, baseline_train_crops, cfg.train.seed)
    two_pass, two_pass_paths = two_pass_summary(
        checkpoint, data_root, out_dir / "two_pass", two_pass_domain, device=device,
        progress=progress,
    )  # fmt: skip
    two_pass_by_domain = {two_pass_domain: two_pass}
    table = evaluation.table
    table["meta"].update(
        {**notes, **_baseline_meta(baselines), **_two_pass_meta(two_pass_by_domain)}
    )
    report = write_report(
        model, cfg, root, table, evaluation.predictions, out_dir / "report", options
    )
    scores = {p.domain: p.scores().summary() for p in evaluation.predictions}
    paths = [*evaluation.paths, *two_pass_paths, report]
    return RunEvaluation(scores, baselines, two_pass_by_domain, report, paths)
