"""Per-domain result tables: physical errors and the official score, as JSON and Markdown.

One row per domain and box source (:mod:`paidvit.eval.boxes`: ``truth`` oracle boxes,
the model's own ``mask`` boxes, a boxes ``file``, or ``submission`` for a scored file),
the sources side by side. For each row: the count, ``E_t`` (m) and ``E_R`` (°) means
and medians, and the official score terms ``S_t`` (= e_t), ``S_R`` (= e_q, radians)
and ``S_pose`` (= S_t + S_R) both with the official zeroing thresholds and without
them. The headline columns use the domain's protocol (thresholds on for lightbox and
sunlamp, off for synthetic validation); the other column is in the JSON and in the
second Markdown table. Every number comes from :func:`paidvit.metrics.speed_score`
through :meth:`DomainPredictions.scores`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..constants import ROTATION_ERROR_THRESHOLD_DEG, TRANSLATION_ERROR_THRESHOLD
from ..errors import UserError
from ..files import read_json, regular_file, write_json, write_text
from ..metrics import PoseScores
from .boxes import DESCRIPTIONS
from .predictions import DomainPredictions, official_thresholds

SCORE_TERMS: dict[str, str] = {"S_t": "e_t", "S_R": "e_q", "S_pose": "score"}
"""Table name → :class:`~paidvit.metrics.PoseScores` field."""


def _stats(summary: Mapping[str, float], field: str) -> dict[str, float]:
    return {"mean": summary[f"{field}_mean"], "median": summary[f"{field}_median"]}


def _score_terms(scores: PoseScores) -> dict[str, dict[str, float]]:
    summary = scores.summary()
    return {name: _stats(summary, field) for name, field in SCORE_TERMS.items()}


def domain_table(pred: DomainPredictions) -> dict[str, Any]:
    """One domain's row: count, E_t, E_R, and the score terms with thresholds on and off."""
    raw = pred.scores(apply_thresholds=False)
    summary = raw.summary()
    row: dict[str, Any] = {
        "domain": pred.domain,
        "count": int(summary["count"]),
        "official_thresholds": official_thresholds(pred.domain),
        "E_t_m": _stats(summary, "E_t_m"),
        "E_R_deg": _stats(summary, "E_R_deg"),
        "thresholds_on": _score_terms(pred.scores(apply_thresholds=True)),
        "thresholds_off": _score_terms(raw),
    }
    if pred.box_iou is not None and len(pred):
        iou = pred.box_iou
        row["box_iou"] = {"mean": float(np.mean(iou)), "median": float(np.median(iou))}
    return row


def results_table(
    predictions: Iterable[DomainPredictions],
    meta: Mapping[str, Any] | None = None,
    descriptions: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The table of every domain and box source given::

        {"sources": {source: description}, "domains": {domain: {source: domain_table}},
         "meta": {...}}

    ``descriptions`` overrides the standard words of a source (e.g. the boxes file's path).
    """
    predictions = list(predictions)
    words = {**DESCRIPTIONS, **(descriptions or {})}
    sources = dict.fromkeys(p.box_source for p in predictions)
    domains: dict[str, dict[str, Any]] = {}
    for p in predictions:
        domains.setdefault(p.domain, {})[p.box_source] = domain_table(p)
    return {
        "sources": {s: words.get(s, s) for s in sources},
        "domains": domains,
        "meta": dict(meta or {}),
    }


def protocol_terms(row: Mapping[str, Any]) -> Mapping[str, Mapping[str, float]]:
    """The score terms of a domain row under its protocol (on for HIL, off for synthetic)."""
    return row["thresholds_on" if row["official_thresholds"] else "thresholds_off"]


TextTable = tuple[list[str], list[list[str]]]
"""A table as text cells: ``(header, rows)``."""
THRESHOLD_NOTE = (
    "S_t, S_R (rad) and S_pose are domain means. Official thresholds (e_t < "
    f"{TRANSLATION_ERROR_THRESHOLD:g} and e_q < {ROTATION_ERROR_THRESHOLD_DEG:g}° count as 0) "
    "are on for lightbox and sunlamp, off for synthetic validation."
)


def table_rows(table: Mapping[str, Any]) -> Iterable[tuple[str, str, Mapping[str, Any]]]:
    """``(domain, source, row)`` of every row, domains in order, the sources side by side."""
    for domain, by_source in table["domains"].items():
        for source in table["sources"]:
            if source in by_source:
                yield domain, source, by_source[source]


def sources_note(table: Mapping[str, Any]) -> str:
    """One sentence naming what every box source of the table is."""
    parts = [f"{name} = {words}" for name, words in table["sources"].items()]
    return "Boxes: " + "; ".join(parts) + "."


def table_cells(table: Mapping[str, Any]) -> tuple[TextTable, TextTable]:
    """The formatted cells of the headline table and of the thresholds on/off table."""
    header = [
        "domain",
        "boxes",
        "N",
        "E_t mean (m)",
        "E_t median (m)",
        "E_R mean (°)",
        "E_R median (°)",
        "S_t",
        "S_R",
        "S_pose",
        "box IoU (median)",
        "thresholds",
    ]
    sides = {"thresholds_on": "on", "thresholds_off": "off"}
    on_off = ["domain", "boxes",
              *(f"{t} ({label})" for label in sides.values() for t in SCORE_TERMS)]  # fmt: skip
    rows, both = [], []
    for name, source, row in table_rows(table):
        terms = protocol_terms(row)
        iou = row.get("box_iou")
        rows.append(
            [
                name,
                source,
                str(row["count"]),
                f"{row['E_t_m']['mean']:.4f}",
                f"{row['E_t_m']['median']:.4f}",
                f"{row['E_R_deg']['mean']:.3f}",
                f"{row['E_R_deg']['median']:.3f}",
                *(f"{terms[t]['mean']:.4f}" for t in SCORE_TERMS),
                "–" if iou is None else f"{iou['median']:.3f}",
                "on" if row["official_thresholds"] else "off",
            ]
        )
        cells = (f"{row[side][t]['mean']:.4f}" for side in sides for t in SCORE_TERMS)
        both.append([name, source, *cells])
    return (header, rows), (on_off, both)


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub Markdown table (no trailing newline)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def to_markdown(table: Mapping[str, Any]) -> str:
    """Markdown: the results per domain and box source, what the sources are, then the
    score terms with and without thresholds."""
    headline, on_off = table_cells(table)
    parts = [markdown_table(*headline), sources_note(table), THRESHOLD_NOTE,
             markdown_table(*on_off)]  # fmt: skip
    return "\n\n".join(parts) + "\n"


def write_tables(
    table: Mapping[str, Any], out_dir: str | Path, stem: str = "metrics"
) -> list[Path]:
    """Write ``<stem>.json`` and ``<stem>.md`` into ``out_dir``; returns both paths."""
    out_dir = Path(out_dir)
    json_path, md_path = out_dir / f"{stem}.json", out_dir / f"{stem}.md"
    write_json(json_path, table, indent=2)
    write_text(md_path, to_markdown(table))
    return [json_path, md_path]


def read_table(path: str | Path) -> dict[str, Any]:
    """Read a ``metrics.json`` written by :func:`write_tables`."""
    path = Path(path)
    regular_file(path, "metrics file", missing="metrics file not found")
    table = read_json(path, "metrics file")
    if not isinstance(table, dict) or not isinstance(table.get("domains"), dict):
        raise UserError(f"{path}: not a paidvit metrics file (no 'domains' object)")
    if not isinstance(table.get("sources"), dict):
        raise UserError(f"{path}: a metrics file of an older paidvit (no 'sources' object: "
                        "one row per box source); evaluate again")  # fmt: skip
    where = _non_finite_key(table["domains"], "domains")
    if where is not None:  # evaluate writes finite numbers only: the file was changed
        raise UserError(f"{path}: {where} is not a finite number; evaluate again")
    return table


def _non_finite_key(value: Any, key: str) -> str | None:
    """The dotted key of the first NaN or infinite number under ``value``, or None."""
    if isinstance(value, float) and not math.isfinite(value):
        return key
    children = value.items() if isinstance(value, dict) else (
        enumerate(value) if isinstance(value, list) else ())  # fmt: skip
    for name, child in children:
        found = _non_finite_key(child, f"{key}.{name}")
        if found is not None:
            return found
    return None
