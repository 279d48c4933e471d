"""One evaluation of a checkpoint: predictions per box source, tables, predictions file, report.

:func:`evaluate_checkpoint` is what ``paidvit evaluate`` and ``paidvit ablate`` run::

    OUT/metrics.json, OUT/metrics.md    per-domain tables, one row per box source
    OUT/predictions.csv                 one row per image and box source
    OUT/report/index.html (+ figures/)  the HTML report (unless report=False)

By default every domain is evaluated with two box sources side by side
(:mod:`paidvit.eval.boxes`): ``truth`` (oracle boxes from the labels, labelled as such)
and the model's own two-pass boxes ``mask`` when it has a mask head (or a boxes file's
boxes, ``file``, when one is given).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..adapt.record import adapted_summary
from ..config import Config
from ..data import SpeedPlusRoot, open_speedplus
from ..data.checks import prepare_records
from ..data.speedplus import canonical_split
from ..errors import UserError
from ..inference.tta import check_tta
from ..models import PaidViT
from .boxes import (
    TRUTH,
    BoxSource,
    check_box_sources,
    default_box_sources,
    label_free_source,
    with_refine,
)
from .predictions import DomainPredictions, check_poses, write_predictions_csv
from .runner import EvalSettings, predict_domain
from .tables import results_table, write_tables

logger = logging.getLogger(__name__)


@dataclass
class EvalOptions:
    """What to evaluate and how; a None means the checkpoint config's ``eval``/``data`` value."""

    domains: Sequence[str] | None = None
    use_ema: bool = True
    device: str = "auto"
    batch_size: int | None = None
    num_workers: int | None = None
    report: bool = True
    gradcam: bool = True
    progress: bool = True
    boxes: Sequence[str] | None = None
    """Box sources (``truth``, ``mask``, ``file``); None: ``truth`` and the model's own
    (``mask`` with a mask head, ``file`` with ``boxes_file``)."""
    boxes_file: str | Path | None = None
    """A boxes file (:mod:`paidvit.eval.boxes_file`) for the ``file`` source."""
    box_source: BoxSource | None = None
    """Any other box source: evaluated alone (wins over ``boxes``)."""
    tta: int | None = None
    """K of the test-time rotation ensemble (:mod:`paidvit.inference.tta`); None: ``eval.tta``."""
    refine: int | None = None
    """Refinement steps of the ``mask`` boxes; None: ``eval.localize_refine``."""


@dataclass
class Evaluation:
    """The result: the table (as in ``metrics.json``), the predictions of every box source
    (``DomainPredictions.box_source``) and every file written."""

    table: dict[str, Any]
    predictions: list[DomainPredictions]
    paths: list[Path] = field(default_factory=list)


def resolve_domains(root: SpeedPlusRoot, requested: Sequence[str] | None, default: Sequence[str]):
    """Canonical domain names to evaluate.

    Explicitly requested domains must have a label file; of the default ones those
    without are skipped with a warning. Raises :class:`UserError` when none is left.
    """
    names = [canonical_split(d) for d in (requested or default)]
    available = set(root.available_splits())
    missing = [n for n in names if n not in available]
    if missing and requested:
        raise UserError(f"{root.label_file(missing[0])}: not found (domain {missing[0]!r})")
    for name in missing:
        logger.warning("skipping %s: %s not found", name, root.label_file(name))
    kept = [n for n in dict.fromkeys(names) if n in available]
    if not kept:
        raise UserError(f"{root.root}: none of the domains {names} has a label file")
    return kept


def checkpoint_identity(path: str | Path) -> dict[str, Any]:
    """``{"path", "bytes", "mtime_ns"}`` of a checkpoint file (to recognise a reused one)."""
    path = Path(path)
    stat = path.stat()
    return {"path": str(path.resolve()), "bytes": stat.st_size, "mtime_ns": stat.st_mtime_ns}


def checkpoint_file(path: str | Path) -> Path:
    """A checkpoint file, or a run folder's ``checkpoints/last.pt``."""
    path = Path(path)
    return path / "checkpoints" / "last.pt" if path.is_dir() else path


def make_box_sources(
    model: PaidViT, cfg: Config, root: SpeedPlusRoot, domains: Sequence[str], options: EvalOptions
) -> list[tuple[str, BoxSource | None]]:
    """``(name, source)`` of every box source to evaluate; the source is None for ``truth``.

    Raises :class:`UserError` for a source the model or the options cannot give, or a
    boxes file that does not match the domains' labelled images.
    """
    if options.box_source is not None:
        return [(options.box_source.name, options.box_source)]
    names = list(options.boxes or default_box_sources(model, options.boxes_file))
    check_box_sources(names, model, options.boxes_file)
    sources: list[tuple[str, BoxSource | None]] = []
    for name in dict.fromkeys(names):
        if name == TRUTH:
            sources.append((TRUTH, None))
            continue
        images = {d: [r.filename for r in root.split(d)] for d in domains}
        folders = {d: str(root.label_file(d)) for d in domains}
        source = label_free_source(name, model, cfg, images, root.camera,
                                   options.boxes_file, folders)  # fmt: skip
        sources.append((name, source))
    return sources


def _meta(ckpt_path: Path, extra: dict, cfg: Config, data_root, settings, seconds: float):
    return {
        "checkpoint": str(ckpt_path),
        "checkpoint_id": checkpoint_identity(ckpt_path),
        "weights": extra["weights"],
        "step": (extra.get("progress") or {}).get("step"),
        "data": str(Path(data_root).resolve()),
        "backbone": cfg.model.backbone.name,
        "img_size": cfg.model.backbone.img_size,
        "nll": cfg.model.nll,
        "paidvit_version": extra.get("paidvit_version"),
        "git_sha": extra.get("git_sha"),
        "device": str(settings.device),
        "tta": settings.tta,
        "localize_refine": cfg.eval.localize_refine,
        "adapted": adapted_summary(extra.get("adapted")),
        "predict_seconds": round(seconds, 2),
    }


def evaluate_checkpoint(
    checkpoint: str | Path, data_root: str | Path, out_dir: str | Path, options: EvalOptions
) -> Evaluation:
    """Evaluate ``checkpoint`` on ``data_root``'s domains with every box source of
    ``options``; write tables, predictions and the report."""
    from ..train import load_model_from_checkpoint
    from ..train.runtime import resolve_device

    device = resolve_device(options.device)
    root = open_speedplus(data_root)
    if options.domains:  # fail on a bad domain before loading the model
        resolve_domains(root, options.domains, ())
    ckpt_path = checkpoint_file(checkpoint).resolve()
    model, cfg, extra = load_model_from_checkpoint(
        ckpt_path, use_ema=options.use_ema, device=device
    )
    cfg = with_refine(cfg, options.refine)
    domains = resolve_domains(root, options.domains, cfg.eval.domains)
    for domain in domains:  # the labels are the reference: an impossible pose is one line
        prepare_records(root, domain, skip_bad=False, skip_hint="")  # before any inference
    sources = make_box_sources(model, cfg, root, domains, options)
    settings = EvalSettings(
        device=device,
        batch_size=options.batch_size or cfg.eval.batch_size,
        num_workers=cfg.data.num_workers if options.num_workers is None else options.num_workers,
        progress=options.progress,
        tta=check_tta(cfg.eval.tta if options.tta is None else options.tta),
    )
    start = time.perf_counter()
    predictions = [predict_domain(model, cfg, root, d, settings, source)
                   for _, source in sources for d in domains]  # fmt: skip
    for p in predictions:
        try:
            check_poses(p)
        except UserError as exc:
            raise UserError(f"{ckpt_path}: the model's prediction is unusable: {exc}") from None
    meta = _meta(ckpt_path, extra, cfg, data_root, settings, time.perf_counter() - start)
    descriptions = {name: getattr(s, "description", name) for name, s in sources if s}
    table = results_table(predictions, meta, descriptions)
    out_dir = Path(out_dir)
    paths = write_tables(table, out_dir)
    paths.append(write_predictions_csv(out_dir / "predictions.csv", predictions))
    if options.report:
        report = write_report(model, cfg, root, table, predictions, out_dir / "report", options)
        paths += [report, report.parent / "figures"]
    return Evaluation(table, predictions, paths)


def report_source(predictions: Sequence[DomainPredictions]) -> str:
    """The box source the report's figures and cases show: the model's own (the first
    that is not ``truth``) when evaluated, else ``truth``."""
    names = list(dict.fromkeys(p.box_source for p in predictions))
    return next((n for n in names if n != TRUTH), names[0] if names else TRUTH)


def write_report(
    model: PaidViT,
    cfg: Config,
    root: SpeedPlusRoot,
    table: dict[str, Any],
    predictions: Sequence[DomainPredictions],
    out_dir: Path,
    options: EvalOptions,
) -> Path:
    """The HTML report with the best/median/worst cases of every domain; returns its path.

    Figures and cases use one box source (:func:`report_source`), named on the page.
    ``model`` is on ``options.device``; ``options.gradcam`` and ``options.progress`` apply.
    """
    from ..train.runtime import resolve_device
    from .cases import collect_cases
    from .report import build_report

    device = resolve_device(options.device)
    source = report_source(predictions)
    shown = [p for p in predictions if p.box_source == source]
    cases = [
        c
        for p in shown
        if len(p)
        for c in collect_cases(model, cfg, root, p, device, options.gradcam)
    ]
    return build_report(out_dir, table, shown, cases, options.progress, source)
