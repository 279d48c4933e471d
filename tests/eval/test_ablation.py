"""``paidvit ablate``: reused runs under one protocol, the cumulative table, reused evaluations."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from paidvit.cli import main
from paidvit.eval.ablation import stage_description
from paidvit.eval.tables import read_table

from .labels import TINY_OVERRIDES, write_random_checkpoint

STAGES = ("configs/g0.yaml", "configs/g1.yaml")


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    base = tmp_path_factory.mktemp("runs")
    return [
        write_random_checkpoint(base / Path(c).stem / "checkpoints" / "last.pt", c, seed=i,
                                with_ema=False).parents[1]
        for i, c in enumerate(STAGES)
    ]  # fmt: skip


def _argv(runs, root, out, *extra: str) -> list[str]:
    sets = [a for o in TINY_OVERRIDES for a in ("--set", o)]
    return ["ablate", "--configs", *STAGES, "--runs", *map(str, runs), "--data", str(root),
            "--out", str(out), "--no-progress", *sets, *extra]  # fmt: skip


@pytest.fixture(scope="module")
def ablation(runs, speedplus_mini, tmp_path_factory) -> tuple[Path, str]:
    """The output folder and the printed text of one ``paidvit ablate`` over reused runs."""
    out = tmp_path_factory.mktemp("ablation")
    capture = io.StringIO()
    with contextlib.redirect_stdout(capture):
        assert main(_argv(runs, speedplus_mini, out)) == 0
    return out, capture.getvalue()


def test_ablation_table_from_reused_runs(ablation):
    out, printed = ablation
    md = (out / "ablation.md").read_text()
    assert md.splitlines()[0].startswith("Box source of every stage: truth, oracle boxes from")
    assert md.splitlines()[2] == (
        "| stage | adds | lightbox E_R (°) | lightbox E_t (m) | sunlamp E_R (°) | sunlamp E_t (m) |"
    )
    table = json.loads((out / "ablation.json").read_text())
    assert [s["stage"] for s in table["stages"]] == ["G0", "G1"] and table["box_source"] == "truth"
    for stage, config in zip(table["stages"], STAGES, strict=True):
        metrics = read_table(out / stage["stage"].lower() / "metrics.json")
        assert stage["metrics"] == metrics
        assert list(metrics["domains"]) == ["lightbox", "sunlamp"]
        lb, sl = metrics["domains"]["lightbox"]["truth"], metrics["domains"]["sunlamp"]["truth"]
        row = (f"| {stage['stage']} | {stage_description(config)} | {lb['E_R_deg']['mean']:.3f} | "
               f"{lb['E_t_m']['mean']:.4f} | {sl['E_R_deg']['mean']:.3f} | "
               f"{sl['E_t_m']['mean']:.4f} |")  # fmt: skip
        assert row in md.splitlines() and row in printed
    assert stage_description(STAGES[1]) == "G0 + the coarse mask branch (BCE + Dice)."
    assert str(out / "ablation.md") in printed


def test_second_run_reuses_the_evaluations(ablation, runs, speedplus_mini):
    out, _ = ablation
    stamp = (out / "g0" / "metrics.json").stat().st_mtime_ns
    assert main(_argv(runs, speedplus_mini, out)) == 0
    assert (out / "g0" / "metrics.json").stat().st_mtime_ns == stamp


def test_a_run_of_another_protocol_is_refused(runs, speedplus_mini, tmp_path, capsys):
    assert main(_argv(runs, speedplus_mini, tmp_path, "--set", "train.epochs=5")) == 2
    err = capsys.readouterr().err
    assert "not the protocol of configs/g0.yaml: config key 'train.epochs' is 90" in err


def test_mask_boxes_need_every_stage_to_have_a_mask_head(runs, speedplus_mini, tmp_path, capsys):
    assert main(_argv(runs, speedplus_mini, tmp_path, "--boxes", "mask")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and "G0 (configs/g0.yaml): --boxes mask: this model has no mask head" in err[0]
    )


def test_one_run_per_config(runs, speedplus_mini, tmp_path, capsys):
    argv = _argv(runs[:1], speedplus_mini, tmp_path)
    assert main(argv) == 2
    assert "--runs names 1 folders for 2 --configs" in capsys.readouterr().err


@pytest.mark.slow
def test_ablation_trains_each_stage(speedplus_mini, tmp_path):
    """The training path: two optimizer steps of each stage, then the table."""
    argv = ["ablate", "--configs", *STAGES, "--data", str(speedplus_mini), "--out", str(tmp_path),
            "--no-progress", *[a for o in TINY_OVERRIDES for a in ("--set", o)],
            "--set", "train.max_steps=2", "--set", "train.batch_size=4"]  # fmt: skip
    assert main(argv) == 0
    for stage in ("g0", "g1"):
        assert (tmp_path / "runs" / stage / "checkpoints" / "last.pt").is_file()
    assert (tmp_path / "ablation.md").read_text().count("\n| G") == 2
