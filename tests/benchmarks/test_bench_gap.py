"""benchmarks/bench_gap.py: gap ratios, recovered share, both docs sections end to end."""

from __future__ import annotations

import json
import math

DOMAINS = ("synthetic/validation", "lightbox", "sunlamp")


def _row(stage, seed, e_r, e_t=0.02, score=0.1):
    """A result row: ``e_r`` maps each domain to its median E_R."""
    domains = {d: {"E_R_deg_median": e_r[d], "e_t_median": e_t, "score": score} for d in DOMAINS}
    return {"stage": stage, "seed": seed, "domains": domains, "train_seconds": 1.0}


def test_gap_ratio_and_recovered_share(bench):
    gap = bench("bench_gap")
    off = _row("G0 no-aug", 0, {"synthetic/validation": 4.0, "lightbox": 12.0, "sunlamp": 16.0})
    on = _row("G0", 0, {"synthetic/validation": 5.0, "lightbox": 9.0, "sunlamp": 17.0})
    assert gap.gap_ratios(off) == {"lightbox": 3.0, "sunlamp": 4.0}
    assert gap.recovered_fraction(off, on, "lightbox") == 0.5  # excess 8° → 4°
    assert gap.recovered_fraction(off, on, "sunlamp") == 0.0  # excess 12° → 12°
    no_gap = _row("G0 no-aug", 0, dict.fromkeys(DOMAINS, 4.0))
    assert math.isnan(gap.recovered_fraction(no_gap, on, "lightbox"))


def test_tiny_run_writes_the_gap_and_the_shift_sections(bench, tmp_path):
    gap = bench("bench_gap")
    doc = tmp_path / "benchmarks.md"
    doc.write_text("# Benchmarks\n\n## Other\n\ntext\n")
    argv = ["--out", str(tmp_path / "out"), "--tiny", "--device", "cpu", "--workers", "1",
            "--write-docs", "--doc", str(doc)]  # fmt: skip
    assert gap.main(argv) == 0
    result = json.loads((tmp_path / "out" / "shift.json").read_text())
    assert [r["stage"] for r in result["rows"]] == ["G0 no-aug", "G0", "G3"]
    text = doc.read_text()
    assert "<!-- bench:gap:start -->" in text and "<!-- bench:shift:start -->" in text
    gap_section = text.split("<!-- bench:gap:start -->")[1].split("<!-- bench:gap:end -->")[0]
    assert "| G0 no-aug | 1 |" in gap_section and "| chance: mean target |" in gap_section
    assert "Augmentation recovers (1 paired seeds)" in gap_section
    assert "| sunlamp | 4 |" in gap_section  # the evaluation images' statistics
    shift = text.split("<!-- bench:shift:start -->")[1].split("<!-- bench:shift:end -->")[0]
    assert "| G3 | 0 |" in shift and "G0 no-aug" not in shift
    # --finished-only: the finished runs re-evaluated, nothing trained, the rest pending
    assert gap.main([*argv, "--seeds", "0", "1", "--finished-only"]) == 0
    again = json.loads((tmp_path / "out" / "shift.json").read_text())
    assert [r["stage"] for r in again["rows"]] == ["G0 no-aug", "G0", "G3"]
    assert again["pending"] == ["G0 no-aug-seed1", "G0-seed1", "G3-seed1"]
    assert not list((tmp_path / "out" / "runs").glob("*-seed1"))
    assert [r["train_seconds"] for r in again["rows"]] == [
        r["train_seconds"] for r in result["rows"]
    ]  # reused runs keep the time of the command that trained them
    assert None not in [r["train_seconds"] for r in again["rows"]]
    assert "pending: G0 no-aug-seed1, G0-seed1, G3-seed1" in doc.read_text()
