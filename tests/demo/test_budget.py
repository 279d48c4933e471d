"""Durations and the step count of a budget."""

from __future__ import annotations

import pytest

from paidvit.demo.budget import format_duration, parse_duration_s, steps_for_budget
from paidvit.errors import UserError


@pytest.mark.parametrize(
    "text, seconds",
    [
        ("2h", 7200),
        ("90m", 5400),
        ("45min", 2700),
        ("30s", 30),
        ("600", 600),
        ("1.5h", 5400),
        ("1h30m", 5400),
        (" 2 h ", 7200),
    ],
)
def test_parse_duration(text, seconds):
    assert parse_duration_s(text) == pytest.approx(seconds)


@pytest.mark.parametrize("text", ["", "two hours", "2x", "-5m", "0s", "h"])
def test_bad_durations_are_user_errors_naming_the_text(text):
    with pytest.raises(UserError, match="--budget"):
        parse_duration_s(text)


@pytest.mark.parametrize("seconds", [5400, 75, 3600, 59, 86399])
def test_format_duration_round_trips(seconds):
    assert parse_duration_s(format_duration(seconds)) == seconds


def test_format_duration_examples():
    assert (format_duration(5400), format_duration(75), format_duration(0)) == (
        "1h30m",
        "1m15s",
        "0s",
    )


def test_steps_fill_the_budget():
    assert steps_for_budget(3600, 1.5) == 2400
    assert steps_for_budget(1, 10.0, min_steps=5) == 5
    assert steps_for_budget(3600, 0.1, max_steps=1000) == 1000
    with pytest.raises(ValueError):
        steps_for_budget(10, 0.0)


def test_a_short_run_caps_the_ema_decay_so_the_random_init_is_forgotten(tmp_path):
    from paidvit.demo.pipeline import RunOptions, build_config, ema_decay_cap
    from paidvit.demo.recipes import RECIPES

    assert ema_decay_cap(800) == pytest.approx(0.99) and ema_decay_cap(1) == 0.0
    lab = RECIPES["lab-cpu"]  # its configured decay, 0.998, is meant for hours
    short = build_config(lab, RunOptions(out=tmp_path), 800).train.ema_decay
    long = build_config(lab, RunOptions(out=tmp_path), 20000).train.ema_decay
    assert short == pytest.approx(0.99) and short**800 < 1e-3 and long == 0.998


def test_lab_budget_marks_are_validated_steps_at_30_min_and_each_doubling():
    from paidvit.demo.budget import LabBudget

    budget = LabBudget.from_rate(7200.0, 0.57)  # 2 h at 0.57 s/step
    assert budget.steps == 12631 and budget.val_every_steps == 1052
    assert budget.marks() == [(1800.0, 3156), (3600.0, 6312), (7200.0, 12631)]
    assert all(step % budget.val_every_steps == 0 for _, step in budget.marks()[:-1])
    assert LabBudget.from_rate(240.0, 0.5).marks() == [(240.0, 480)]  # shorter than 30 min
    assert [s for s, _ in LabBudget.from_rate(4 * 3600, 1.0).marks()] == [1800, 3600, 7200, 14400]
