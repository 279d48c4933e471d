"""The HTML evaluation report: one page that opens offline, PNG figures in a folder beside it.

::

    OUT/report/index.html
    OUT/report/figures/*.png      matplotlib figures referenced by relative paths

The page holds the run's metadata, the per-domain tables (:func:`tables.table_cells`),
error histograms and CDFs, errors against distance, the σ-calibration plot of each
domain when the model predicts log-variances (NLL on), and per domain the best, median
and worst image: the pose overlay (ground truth solid, prediction dashed, projected
Tango wireframe, E_R / E_t) next to the crop's PAUP attention and uncertainty, the
Grad-CAM of the pose output and the predicted vs true mask. No script, no external
stylesheet, no network access.
"""

from __future__ import annotations

import html
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from ..files import ensure_dir, write_text
from . import figures
from .cases import Case
from .predictions import DomainPredictions
from .tables import THRESHOLD_NOTE, sources_note, table_cells

HIDDEN_META: tuple[str, ...] = ("checkpoint_id",)
"""Metadata kept in metrics.json but not shown on the page."""
_CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; margin: 2em auto;
       max-width: 1500px; color: #1d1d1f; padding: 0 1em; }
h1 { font-size: 1.6em; }
h2 { border-bottom: 1px solid #ddd; padding-bottom: .2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: .6em 0; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: right; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
.note { color: #555; font-size: .9em; max-width: 60em; }
.row { display: flex; flex-wrap: wrap; gap: 1em; align-items: flex-start; margin: .6em 0; }
img { max-width: 100%; border: 1px solid #eee; }
.meta td, .meta th { text-align: left; }
.case { display: flex; gap: 1em; align-items: flex-start; margin: .6em 0; }
.case img.overlay { width: 27%; } .case img.maps { width: 71%; }
"""


def slug(text: str) -> str:
    """A file-name-safe ``text``: ``"synthetic/validation"`` → ``"synthetic-validation"``."""
    return re.sub(r"[^A-Za-z0-9_.]+", "-", text).strip("-")


def _html_table(header: list[str], rows: list[list[str]], cls: str = "") -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows
    )
    klass = f' class="{cls}"' if cls else ""
    return f"<table{klass}><tr>{head}</tr>{body}</table>"


def _img(src: str, alt: str, cls: str = "") -> str:
    klass = f' class="{cls}"' if cls else ""
    return f'<img src="{html.escape(src)}" alt="{html.escape(alt)}"{klass}>'


def _global_figures(predictions: Sequence[DomainPredictions], fig_dir: Path) -> list[str]:
    """Error distributions and calibration plots; returns the HTML blocks."""
    blocks = []
    plots = [
        ("errors_hist", figures.error_histograms),
        ("errors_cdf", figures.error_cdfs),
        ("errors_vs_distance", figures.error_vs_distance),
    ]
    for name, plot in plots:
        figures.save_png(plot(predictions), fig_dir / f"{name}.png")
        blocks.append(_img(f"figures/{name}.png", name.replace("_", " ")))
    html_blocks = ["<h2>Error distributions</h2>", '<div class="row">', *blocks, "</div>"]
    calibrated = [p for p in predictions if p.logvar is not None and p.residual is not None]
    if calibrated:
        html_blocks += ["<h2>Uncertainty calibration</h2>", '<div class="row">']
        for pred in calibrated:
            name = f"calibration_{slug(pred.domain)}.png"
            fig = figures.calibration_figure(pred.residual, pred.logvar)
            fig.axes[0].set_title(f"σ calibration · {pred.domain}")
            figures.save_png(fig, fig_dir / name)
            html_blocks.append(_img(f"figures/{name}", f"calibration {pred.domain}"))
        html_blocks += [
            "</div>",
            '<p class="note">Equal-count bins of the predicted σ of '
            "the pose-head outputs against the RMS of the actual residual; a "
            "calibrated model lies on the dashed diagonal.</p>",
        ]
    return html_blocks


def _source_note(table: Mapping[str, Any], source: str | None) -> list[str]:
    if source is None:
        return []
    words = table.get("sources", {}).get(source, source)
    text = (f"Figures and example images below: {source} boxes ({words}); the example "
            "crops are the ground-truth-box crops.")  # fmt: skip
    return [f'<p class="note">{html.escape(text)}</p>']


def _case_blocks(cases: Sequence[Case], fig_dir: Path, progress: bool) -> list[str]:
    blocks: list[str] = []
    domain = None
    for case in tqdm(cases, desc="report figures", unit="case", disable=not progress):
        if case.domain != domain:
            domain = case.domain
            blocks.append(f"<h2>{html.escape(domain)}: best, median and worst image</h2>")
        stem = f"{slug(case.domain)}_{case.kind}"
        figures.save_png(figures.overlay_figure(case.overlay), fig_dir / f"{stem}_overlay.png")
        title = f"{case.domain} · {case.kind} · {case.filename} (input crop)"
        figures.save_png(figures.token_maps_figure(case.maps, title), fig_dir / f"{stem}_maps.png")
        blocks += [
            '<div class="case">',
            _img(f"figures/{stem}_overlay.png", f"{stem} overlay", "overlay"),
            _img(f"figures/{stem}_maps.png", f"{stem} maps", "maps"),
            "</div>",
        ]
    if cases:
        blocks.append(
            '<p class="note">Overlays: ground truth solid (cyan wireframe), '
            "prediction dashed (orange); body axes x red, y green, z blue. Maps on "
            "the model's input crop: PAUP attention α and patch log σ² per patch, "
            "Grad-CAM of the pose output on the last ViT block, predicted mask "
            "probability with the true mask's outline. Grey images are shown from black to "
            f"their {figures.DISPLAY_PERCENTILE:g}th percentile.</p>"
        )
    return blocks


def _adapted_note(meta: Mapping[str, Any]) -> list[str]:
    """A line on top saying that the checkpoint is adapted, and from what (else nothing)."""
    from ..adapt.record import describe_adapted

    summary = meta.get("adapted")
    if not summary:
        return []
    return [f'<p class="adapted"><strong>{html.escape(describe_adapted(summary))}</strong></p>']


def build_report(
    out_dir: str | Path,
    table: Mapping[str, Any],
    predictions: Sequence[DomainPredictions],
    cases: Sequence[Case] = (),
    progress: bool = True,
    source: str | None = None,
) -> Path:
    """Write ``out_dir/index.html`` and its ``figures/``; returns the HTML path.

    ``predictions`` and ``cases`` are those of one box source, ``source`` (named on the
    page); the tables show every source of ``table``."""
    out_dir = Path(out_dir)
    fig_dir = ensure_dir(out_dir / "figures")
    meta = table.get("meta", {})
    (headline, on_off) = table_cells(table)
    body = [
        "<h1>paidvit evaluation report</h1>",
        *_adapted_note(meta),
        _html_table(
            ["key", "value"],
            [[str(k), str(v)] for k, v in meta.items() if k not in HIDDEN_META],
            "meta",
        ),
        "<h2>Results per domain</h2>",
        _html_table(*headline),
        f'<p class="note">{html.escape(sources_note(table))} {html.escape(THRESHOLD_NOTE)}</p>',
        _html_table(*on_off),
        *_source_note(table, source),
        *_global_figures(predictions, fig_dir),
        *_case_blocks(cases, fig_dir, progress),
    ]
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>paidvit evaluation report</title><style>{_CSS}</style></head>"
        "<body>\n" + "\n".join(body) + "\n</body></html>\n"
    )
    return write_text(out_dir / "index.html", page)
