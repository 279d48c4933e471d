"""The sweep's classification: one-line refusals, silent successes, tracebacks, hangs,
changed protected files (the counts in docs/reliability.md rest on it)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture
def sweep(bench):
    return bench("sweep.runner"), bench("reliability_sweep")


def _case(runner, argv, **kw):
    return runner.Case("config show", "test", "a case", lambda ctx: argv, **kw)


def test_a_one_line_refusal_is_handled_and_a_silent_success_is_wrong(sweep, tmp_path):
    runner, _ = sweep
    refused = runner.run_case(
        _case(runner, ["config", "show", "nope.yaml"]), tmp_path, tmp_path / "a"
    )
    assert (refused.outcome, refused.rc) == ("handled", 2), refused
    accepted = runner.run_case(_case(runner, ["config", "ranges"]), tmp_path, tmp_path / "b")
    assert (accepted.outcome, accepted.reason) == ("wrong", "exit 0 on a fault")


def test_a_refusal_for_another_reason_is_not_counted_as_handled(sweep, tmp_path):
    runner, _ = sweep
    case = _case(runner, ["config", "show", "nope.yaml"], expect_in="train.epochs")
    res = runner.run_case(case, tmp_path, tmp_path / "a")
    assert res.outcome == "wrong" and "not naming 'train.epochs'" in res.reason


def test_tracebacks_hangs_signals_and_changed_files_are_classified(sweep, tmp_path):
    runner, _ = sweep
    ctx = runner.Ctx(world=tmp_path, dir=tmp_path)
    case = _case(runner, [])

    def classify(rc, stderr, before=None):
        res = runner.Result(rc=rc, stderr=stderr, seconds=0.0)
        runner._classify(case, ctx, res, before or {})
        return res.outcome

    assert classify(99, "Traceback (most recent call last):\n  ...\nKeyError: 'x'\n") == "traceback"
    assert classify(None, "") == "hang"
    assert classify(-11, "") == "crash"
    kept = tmp_path / "kept.txt"
    kept.write_text("before")
    digest = runner._digest(kept)
    kept.write_text("after")
    assert classify(2, "paidvit x: error: no\n", {kept: digest}) == "wrong"
    assert classify(2, "paidvit x: error: no\n") == "handled"


def test_the_summary_counts_every_outcome(sweep):
    _, script = sweep
    results = [
        {"command": "score", "fault": "csv", "name": "n", "outcome": "handled", "reason": "r"},
        {"command": "score", "fault": "csv", "name": "m", "outcome": "wrong", "reason": "a|b"},
    ]
    text = script.summarise(results)
    assert text.startswith("2 cases: 1 handled, 0 traceback, 1 wrong, 0 hang, 0 crash.")
    assert "| score | 2 | 1 | 0 | 1 | 0 | 0 |" in text and "a\\|b" in text
    assert Path(script.__file__).name == "reliability_sweep.py"
