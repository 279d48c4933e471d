"""NaN injection: a non-finite step makes no update and is counted; too many in a row stop
training with a one-line message, the last good checkpoint intact."""

from __future__ import annotations

import json

import torch

from paidvit.cli import main
from paidvit.losses import PaidVitObjective
from paidvit.train.checkpoint import load_checkpoint

from .conftest import train_args


def _inject_nan(monkeypatch, bad_calls) -> None:
    """Make the objective's total NaN (so also every gradient) on the listed calls (1-based)."""
    original = PaidVitObjective.__call__
    calls = {"n": 0}

    def call(self, model, batch):
        calls["n"] += 1
        out = original(self, model, batch)
        if bad_calls(calls["n"]):
            out.total = out.total * float("nan")
        return out

    monkeypatch.setattr(PaidVitObjective, "__call__", call)


def _events(run, name: str) -> list[dict]:
    lines = (run / "metrics.jsonl").read_text().splitlines()
    return [r for r in map(json.loads, lines) if r["event"] == name]


def test_isolated_nonfinite_steps_are_skipped_counted_and_logged(
    monkeypatch, tmp_path, speedplus_mini
):
    _inject_nan(monkeypatch, lambda n: n in (2, 5))
    run = tmp_path / "run"
    assert main(train_args(speedplus_mini, run, "--set", "train.epochs=1")) == 0
    ckpt = load_checkpoint(run)
    assert ckpt["progress"]["step"] == 4, "6 batches, 2 without an update"
    assert ckpt["progress"]["batch_in_epoch"] == 0 and ckpt["progress"]["epoch"] == 1
    assert ckpt["progress"]["nonfinite_total"] == 2
    adam_steps = {int(s["step"]) for s in ckpt["optimizer"]["state"].values()}
    assert adam_steps == {4}, "AdamW stepped only on finite batches"
    assert all(torch.isfinite(t).all() for t in ckpt["model"].values() if t.is_floating_point())
    assert [r["step"] for r in _events(run, "nonfinite")] == [1, 3]  # updates done before
    assert _events(run, "end")[0]["nonfinite_total"] == 2


def test_too_many_in_a_row_stop_with_the_last_good_checkpoint(
    monkeypatch, capsys, tmp_path, speedplus_mini
):
    _inject_nan(monkeypatch, lambda n: n >= 4)
    run = tmp_path / "run"
    args = train_args(speedplus_mini, run, "--set", "train.max_nonfinite_in_row=3")
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("paidvit train: error: training stopped: 3 non-finite steps in a row")
    assert f"{run / 'checkpoints' / 'last.pt'} (step 2)" in err
    ckpt = load_checkpoint(run)
    assert ckpt["progress"]["step"] == 2 and ckpt["progress"]["nonfinite_total"] == 0
    assert all(torch.isfinite(t).all() for t in ckpt["model"].values() if t.is_floating_point())
    assert len(_events(run, "nonfinite")) == 3
