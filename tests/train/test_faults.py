"""Faults during training.

NaN injection: a non-finite step makes no update and is counted; too many in a row stop
training with a one-line message, the last good checkpoint intact. Failed checkpoint
writes leave the previous file. SIGTERM: a checkpoint at the next step, exit status 75.
"""

from __future__ import annotations

import json
import logging
import os
import signal

import torch

from paidvit.cli import main
from paidvit.losses import PaidVitObjective
from paidvit.train.checkpoint import load_checkpoint
from paidvit.train.cli import EXIT_REQUEUE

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


def test_failed_checkpoint_writes_keep_the_previous_file_and_training_goes_on(
    monkeypatch, tmp_path, speedplus_mini
):
    real_save, calls = torch.save, {"n": 0}

    def save(obj, f, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 1:  # the step-2 checkpoint is written, every later write fails
            f.write(b"partial")
            raise OSError(28, "No space left on device")
        return real_save(obj, f, *args, **kwargs)

    monkeypatch.setattr(torch, "save", save)
    run = tmp_path / "run"
    assert main(train_args(speedplus_mini, run, "--set", "train.epochs=1")) == 0
    monkeypatch.setattr(torch, "save", real_save)
    assert load_checkpoint(run)["progress"]["step"] == 2
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["last.pt"]
    failed = _events(run, "checkpoint_failed")
    assert [r["step"] for r in failed] == [4, 6, 6, 6]  # step 4, epoch end, last + best
    assert all("no space left on device" in r["error"] for r in failed)


def test_sigterm_checkpoints_at_the_next_step_and_exits_for_a_requeue(
    monkeypatch, caplog, capsys, tmp_path, speedplus_mini
):
    original = PaidVitObjective.__call__
    calls = {"n": 0}

    def call(self, model, batch):
        calls["n"] += 1
        if calls["n"] == 3:
            os.kill(os.getpid(), signal.SIGTERM)  # as a scheduler would, mid-step
        return original(self, model, batch)

    monkeypatch.setattr(PaidVitObjective, "__call__", call)
    run = tmp_path / "run"
    assert main(train_args(speedplus_mini, run, "--set", "train.epochs=1")) == EXIT_REQUEUE
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL, "handler restored"
    assert f"continue with: paidvit train --resume {run}" in capsys.readouterr().err
    progress = load_checkpoint(run)["progress"]
    assert (progress["step"], progress["batch_in_epoch"]) == (3, 3)
    assert _events(run, "end")[0]["interrupted"] is True
    assert load_checkpoint(run)["scheduler"]["t_initial"] == 6 - 3  # 1 epoch, 3 warm-up
    caplog.set_level(logging.WARNING)
    assert main(["train", "--resume", str(run), "--set", "train.epochs=2"]) == 0
    assert "LR schedule differs" in caplog.text, "a longer run gets a longer schedule"
    ckpt = load_checkpoint(run)
    assert ckpt["progress"]["step"] == 12 and ckpt["scheduler"]["t_initial"] == 12 - 3
