"""The synthetic→HIL gap: G0 trained on the synthetic domain only, with the photometric
augmentation off and on, evaluated on synthetic validation, lightbox and sunlamp; then
the G0-vs-G3 illumination-shift study on the same runs' budget and seeds.

::

    python benchmarks/bench_gap.py --out runs/gap --poses corridor --cone-deg 5 \\
        --roll-deg 45 --train-images 8000 --steps 1500 --seeds 0 1 2 --write-docs

The machinery is ``bench_shift.py``'s (one generated dataset, one budget, resumable run
folders ``OUT/runs/<stage>-seed<s>``, finished runs re-evaluated, results after every
run in ``OUT/shift.json``); this script runs the stages ``g0-noaug``, ``g0`` and ``g3``
and writes two sections of ``docs/benchmarks.md``: "gap" (G0 without and with the
augmentation: per domain median E_R, median e_t and score, the gap ratio HIL ÷
validation of median E_R and median e_t, each HIL result as a fraction of the chance
row, and how much of the gap the augmentation recovers, then the evaluation images'
statistics per domain: contrast, visible and seen keypoints, shadowed foreground,
saturated pixels, re-rendered from the dataset's seed into a temporary folder; the
images are those of ``OUT/data``) and "shift" (G0 vs G3, as ``bench_shift.py`` writes it).
``--stages`` runs a subset (e.g. ``g0-noaug g0`` first).
"""

from __future__ import annotations

import logging
import statistics
from pathlib import Path
from typing import Any

import bench_shift
from common import replace_section

logger = logging.getLogger("benchmarks.gap")

STAGES = ("g0-noaug", "g0", "g3")
GAP_STAGES = ("G0 no-aug", "G0")
SHIFT_STAGES = ("G0", "G3")
VALIDATION = "synthetic/validation"
HIL = ("lightbox", "sunlamp")
SECTION = "gap"


DIGITS = {"E_R_deg_median": 2, "e_t_median": 4, "score": 3}


def _mean_sd(values: list[float], digits: int = 2) -> str:
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.fmean(values):.{digits}f} ± {sd:.{digits}f}"


def gap_ratios(row: dict[str, Any], key: str = "E_R_deg_median") -> dict[str, float]:
    """HIL ÷ validation of one run's ``key``, per HIL domain."""
    val = row["domains"][VALIDATION][key]
    return {d: row["domains"][d][key] / max(val, 1e-12) for d in HIL}


def recovered_fraction(off: dict[str, Any], on: dict[str, Any], domain: str) -> float:
    """The share of the no-augmentation run's excess HIL error that augmentation removes:
    ``1 − (E_on(domain) − E_on(val)) / (E_off(domain) − E_off(val))`` on median E_R."""

    def excess(row: dict[str, Any]) -> float:
        d = row["domains"]
        return d[domain]["E_R_deg_median"] - d[VALIDATION]["E_R_deg_median"]

    return 1.0 - excess(on) / excess(off) if excess(off) > 0 else float("nan")


def _by_stage(rows: list[dict[str, Any]], stage: str) -> list[dict[str, Any]]:
    return [r for r in rows if r["stage"] == stage]


def _table(head: list[str], rows: list[dict[str, Any]], cells) -> list[str]:
    """A Markdown table: one line per gap stage with runs, ``cells(done)`` after its name
    and seed count."""
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for stage in GAP_STAGES:
        done = _by_stage(rows, stage)
        if done:
            lines.append("| " + " | ".join([stage, str(len(done)), *cells(done)]) + " |")
    return lines


def _stage_table(rows: list[dict[str, Any]], chance: dict[str, Any] | None) -> list[str]:
    """Per stage and domain: median E_R / median e_t / score, mean ± SD over seeds."""
    domains = (VALIDATION, *HIL)
    head = ["stage", "seeds", *(f"{d.split('/')[-1]} median E_R (°) / median e_t / score"
                                for d in domains)]  # fmt: skip

    def cells(done: list[dict[str, Any]]) -> list[str]:
        return [" / ".join(_mean_sd([r["domains"][d][k] for r in done], digits)
                           for k, digits in DIGITS.items()) for d in domains]  # fmt: skip

    lines = _table(head, rows, cells)
    if chance:
        cells = ["chance: mean target", "–"]
        for d in domains:
            c = chance[d]
            cells.append(f"{c['E_R_deg_median']:.2f} / {c['e_t_median']:.4f} / {c['score']:.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _gap_table(rows: list[dict[str, Any]], chance: dict[str, Any] | None) -> list[str]:
    """Per stage: gap ratios of median E_R and median e_t, and the HIL E_R ÷ chance."""
    head = ["stage", "seeds"]
    for d in HIL:
        head += [f"{d} gap ratio E_R", f"{d} gap ratio e_t", f"{d} E_R ÷ chance"]

    def cells(done: list[dict[str, Any]]) -> list[str]:
        out = []
        for d in HIL:
            out.append(_mean_sd([gap_ratios(r)[d] for r in done]))
            out.append(_mean_sd([gap_ratios(r, "e_t_median")[d] for r in done]))
            of_chance = [r["domains"][d]["E_R_deg_median"] / chance[d]["E_R_deg_median"]
                         for r in done] if chance else None  # fmt: skip
            out.append(_mean_sd(of_chance) if of_chance else "–")
        return out

    lines = _table(head, rows, cells)
    if chance:
        cells = ["chance: mean target", "–"]
        for d in HIL:
            cells += [f"{chance[d]['E_R_deg_median'] / chance[VALIDATION]['E_R_deg_median']:.2f}",
                      f"{chance[d]['e_t_median'] / chance[VALIDATION]['e_t_median']:.2f}",
                      "1"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _recovery_lines(rows: list[dict[str, Any]]) -> list[str]:
    """What augmentation recovers, seed by seed (same seed: same data order and init)."""
    off = {r["seed"]: r for r in _by_stage(rows, GAP_STAGES[0])}
    on = {r["seed"]: r for r in _by_stage(rows, GAP_STAGES[1])}
    seeds = sorted(set(off) & set(on))
    if not seeds:
        return []
    parts = []
    for d in HIL:
        fractions = [recovered_fraction(off[s], on[s], d) for s in seeds]
        ratio_off = [gap_ratios(off[s])[d] for s in seeds]
        ratio_on = [gap_ratios(on[s])[d] for s in seeds]
        parts.append(
            f"{d}: gap ratio {statistics.fmean(ratio_off):.2f} → {statistics.fmean(ratio_on):.2f}, "
            f"recovered share of the excess median E_R {_mean_sd(fractions)} "
            f"(per seed {', '.join(f'{f:.2f}' for f in fractions)})"
        )
    return [f"Augmentation recovers ({len(seeds)} paired seeds): " + "; ".join(parts) + "."]


def evaluation_statistics(spec, workers: int) -> dict[str, dict[str, float]]:
    """``{domain: DomainStats as a dict}`` of the evaluation splits of the dataset ``spec``
    (:class:`paidvit.demo.recipes.DatasetSpec`), rendered anew: the same images as its
    ``OUT/data`` (an image depends only on the seed, split and index)."""
    import tempfile
    from dataclasses import asdict

    from paidvit.synth import generate_dataset

    with tempfile.TemporaryDirectory() as tmp:
        summary = generate_dataset(
            Path(tmp) / "data", n_train=0, n_val=spec.n_val, n_lightbox=spec.n_lightbox,
            n_sunlamp=spec.n_sunlamp, size=spec.size, seed=spec.seed, workers=workers,
            progress=False, pose_sampler=spec.pose_sampler(),
        )  # fmt: skip
    return {domain: asdict(stats) for domain, stats in summary.domain_stats.items()}


def _statistics_lines(stats: dict[str, dict[str, float]] | None) -> list[str]:
    """The evaluation images' statistics table (nothing without ``stats``)."""
    if not stats:
        return []
    lines = [
        "The evaluation images (docs/synth.md's statistics: contrast of the spacecraft against "
        "the ring around it, keypoints in view and not hidden / standing out from their "
        "surroundings, foreground no light reaches, pixels ≥ 250):",
        "",
        "| domain | images | contrast | keypoints visible / seen | shadowed fg | saturated |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for domain, s in stats.items():
        name = VALIDATION if domain == "synthetic" else domain  # no training images rendered
        lines.append(
            f"| {name} | {s['images']} | {s['contrast']:.3f} | {s['keypoints_visible']:.2f} / "
            f"{s['keypoints_seen']:.2f} | {s['shadowed_fraction']:.3f} | "
            f"{s['saturated_fraction']:.4f} |"
        )
    return [*lines, ""]


def gap_markdown(result: dict[str, Any]) -> str:
    """The "gap" section body."""
    rows, chance = result["rows"], result.get("chance")
    m = result["machine"]
    text = [
        f"Budget of every run: {result['budget']}.",
        "",
        "Mean ± SD over seeds of the per-seed values:",
        "",
        *_stage_table(rows, chance),
        "",
        "Gap ratio = the domain's median ÷ synthetic validation's median (per seed, then "
        "mean ± SD); E_R ÷ chance = the domain's median E_R ÷ the chance row's on that domain "
        "(1 = no better than predicting the training mean):",
        "",
        *_gap_table(rows, chance),
        "",
        *_recovery_lines(rows),
        "",
        *_statistics_lines(result.get("domain_stats")),
        "Runs: "
        + ", ".join(f"{r['stage']}-seed{r['seed']}" for r in rows)
        + (f"; pending: {', '.join(result['pending'])}" if result.get("pending") else "")
        + ".",
        f"Machine: {m['cpu']} ({m['available_cores']} cores), torch {m['torch']}, git {m['git']}; "
        f"{m['date_utc']}; load average at the start {m['load_average_start']}. Training "
        f"seconds per run: {bench_shift.training_seconds(rows)}",
        f"Command: `{result['command']}`",
    ]
    return "\n".join(text)


def write_sections(result: dict[str, Any], doc: Path, domain_stats=None) -> None:
    """The "gap" section (with ``domain_stats``, the evaluation images' statistics) and,
    once G3 has run, the "shift" section (G0 vs G3 only)."""
    text = doc.read_text() if doc.is_file() else ""
    result = {**result, "domain_stats": domain_stats}
    text = replace_section(text, SECTION, gap_markdown(result))
    shift_rows = [r for r in result["rows"] if r["stage"] in SHIFT_STAGES]
    if any(r["stage"] == "G3" for r in shift_rows):
        labels = {f"{r['stage']}-seed{r['seed']}" for r in shift_rows}
        planned = [p for p in result["planned"] if p.rsplit("-seed", 1)[0] in SHIFT_STAGES]
        shift = {**result, "rows": shift_rows, "planned": planned,
                 "pending": [p for p in planned if p not in labels]}  # fmt: skip
        text = replace_section(text, bench_shift.SECTION, bench_shift.markdown(shift))
    doc.write_text(text)


def main(argv: list[str] | None = None) -> int:
    parser = bench_shift.arguments(__doc__.split("::")[0].strip(), STAGES)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    doc = Path(args.doc)
    stats = None
    if args.write_docs:
        from paidvit.train.runtime import resolve_device

        spec = bench_shift.shift_recipe(args, resolve_device(args.device).type).dataset
        stats = evaluation_statistics(spec, args.workers)
    bench_shift.run(args, report=(lambda result: write_sections(result, doc, stats))
                    if args.write_docs else None)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
