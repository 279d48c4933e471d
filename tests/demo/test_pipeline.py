"""The demo and lab pipelines end to end at smoke scale (tiny dataset and model, 2 steps)."""

from __future__ import annotations

import json

import pytest

from paidvit.cli import main
from paidvit.demo.calibrate import thread_candidates
from paidvit.demo.pipeline import EVAL_DOMAINS, RunOptions, run_demo, run_lab
from paidvit.demo.recipes import RECIPES
from paidvit.demo.summary import format_result
from paidvit.errors import UserError


def _options(out, **kw) -> RunOptions:
    return RunOptions(
        out=out, device="cpu", smoke=True, workers=1, progress=False, gradcam=False, **kw
    )


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    return out, run_demo(_options(out))


def test_demo_writes_run_evaluation_report_and_summary(demo):
    out, result = demo
    assert (out / "data" / "demo_dataset.json").is_file()
    assert (out / "run" / "checkpoints" / "last.pt").is_file()
    assert result.report == (out / "eval" / "report" / "index.html").resolve()
    assert result.report.is_file()
    assert result.training == "trained" and result.cfg.train.max_steps == 2
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["model"]) == list(EVAL_DOMAINS)
    for domain in EVAL_DOMAINS:
        assert set(summary["baselines"][domain]) == {"mean target", "random draw", "box-centre ray"}
        assert summary["model"][domain]["count"] == 4
    assert summary["learning_curve"]["val_E_R_deg_median"][-1]["step"] == 2
    two_pass = summary["two_pass"]["synthetic/validation"]
    assert two_pass["count"] == 4 and 0.0 <= two_pass["box_iou_median"] <= 1.0
    assert (out / "eval" / "two_pass" / "predictions.csv").is_file()


def test_the_report_and_the_screen_state_the_pose_distribution_and_baselines(demo):
    out, result = demo
    page = result.report.read_text()
    assert "approach corridor" in page and "NOT full SO(3)" in page
    assert "chance (mean target), lightbox" in page
    text = format_result(result)
    assert "chance: random draw" in text and str(result.report) in text
    assert "learning curve (start → end)" in text and "median E_R" in text
    assert "detector-free (two-pass)" in text and "| own (two-pass) |" in text
    assert "synthetic/validation, two-pass: median box IoU" in text
    assert "full-SO(3) goal" not in text  # the corridor makes no full-SO(3) claim
    assert (out / "summary.md").read_text().startswith("# paidvit demo-cpu-smoke")


def test_a_run_of_another_budget_is_refused_before_training(demo):
    out, _ = demo
    with pytest.raises(UserError, match=r"train\.max_steps: 2 → 3"):
        run_demo(_options(out, steps=3))


def test_recipes_name_existing_g3_family_configs():
    from paidvit.config import load_config

    for recipe in RECIPES.values():
        cfg = load_config(recipe.config_path())
        assert cfg.loss.ppc > 0 and cfg.loss.se2 > 0 and cfg.loss.illum > 0 and cfg.loss.mask > 0
        assert cfg.model.idtd and cfg.model.paup and cfg.model.nll and cfg.augment.fpm.p > 0
        poses = recipe.dataset.poses
        assert poses == ("corridor" if recipe.name == "demo-cpu" else "uniform")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["demo", "--steps", "0"], "argument --steps: must be in 1..100000000, got 0"),
        (["lab", "--budget", "soon"], "--budget: cannot read 'soon'"),
    ],
)
def test_cli_mistakes_are_one_line_exit_2(argv, message, capsys, tmp_path):
    assert main([*argv, "--out", str(tmp_path / "x"), "--smoke"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


@pytest.mark.slow
def test_lab_trains_for_a_budget_then_reuses_the_finished_run(tmp_path):
    first = run_lab(_options(tmp_path, budget_s=2.0))
    assert first.training == "trained" and first.cfg.train.max_steps >= 1
    assert first.recipe.dataset.poses == "uniform"
    assert first.budget is not None and first.budget.steps == first.cfg.train.max_steps
    stored = json.loads((tmp_path / "lab_budget.json").read_text())
    assert stored["steps"] == first.budget.steps
    assert first.cfg.train.cpu_threads in thread_candidates(first.cfg)  # the calibrated count
    config_yaml = (tmp_path / "run" / "config.yaml").read_text()
    assert f"cpu_threads: {first.cfg.train.cpu_threads}" in config_yaml
    summary_md = (tmp_path / "summary.md").read_text()
    assert "learning curve over the budget" in summary_md
    assert "synthetic/validation, full-SO(3) goal: median E_R" in summary_md
    again = run_lab(_options(tmp_path, budget_s=99.0))  # a started run keeps its budget
    assert again.training == "reused" and again.cfg.train.max_steps == first.cfg.train.max_steps
    assert again.budget == first.budget


def test_cpu_threads_leave_a_core_per_loader_worker():
    import os

    import torch

    from paidvit.config import load_config
    from paidvit.demo.pipeline import set_cpu_threads

    before = torch.get_num_threads()
    try:
        cores = len(os.sched_getaffinity(0))
        for workers in (0, 1, cores + 3):
            cfg = load_config(None, ["train.device=cpu", f"data.num_workers={workers}"])
            assert set_cpu_threads(cfg) == max(1, cores - workers)
        cfg = load_config(None, ["train.device=cpu", "data.num_workers=1", "train.cpu_threads=3"])
        assert set_cpu_threads(cfg) == 3  # an explicit count wins
    finally:
        torch.set_num_threads(before)


def test_no_progress_silences_every_bar_training_included(tmp_path, capsys):
    argv = ["demo", "--smoke", "--out", str(tmp_path), "--workers", "1", "--no-progress",
            "--no-gradcam"]  # fmt: skip
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "batch/s" not in captured.err and "it/s" not in captured.err
    assert "learning curve" in captured.out
