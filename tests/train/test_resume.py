"""Exact resume: a run killed with SIGKILL mid-epoch and resumed ends bitwise where an
uninterrupted run ends (CPU, ``train.deterministic``, ``num_workers=0``); the same with
the batched device augmentation (stopped by SIGTERM, in-process)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch

from paidvit.cli import main
from paidvit.data.gpu_augment import DeviceAugment
from paidvit.losses import PaidVitObjective
from paidvit.train.checkpoint import load_checkpoint
from paidvit.train.cli import EXIT_REQUEUE

from .conftest import (
    DETERMINISTIC,
    REFERENCE_STEPS,
    run_paidvit,
    subprocess_env,
    train_args,
)


def _kill_after_a_mid_epoch_checkpoint(args: list[str], last: Path, timeout: float = 240) -> dict:
    """Start ``paidvit ARGS``; SIGKILL it once ``last`` holds a checkpoint inside epoch 0."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "paidvit", *args],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=subprocess_env(),
    )  # fmt: skip
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if last.is_file():
                progress = load_checkpoint(last)["progress"]
                if progress["epoch"] == 0 and progress["batch_in_epoch"] > 0:
                    proc.send_signal(signal.SIGKILL)
                    break
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            proc.kill()
        _, err = proc.communicate()
    assert proc.returncode == -signal.SIGKILL, f"not killed mid-run: {err[-2000:]}"
    return load_checkpoint(last)["progress"]


def _train_records(run: Path) -> list[tuple[int, float]]:
    lines = (run / "metrics.jsonl").read_text().splitlines()
    return [(r["step"], r["loss"]) for r in map(json.loads, lines) if r["event"] == "train"]


def test_sigkill_mid_epoch_then_resume_matches_an_uninterrupted_run(
    tmp_path, speedplus_mini, reference_run
):
    reference = reference_run
    run = tmp_path / "killed"
    args = train_args(speedplus_mini, run, *DETERMINISTIC)
    at = _kill_after_a_mid_epoch_checkpoint(args, run / "checkpoints" / "last.pt")
    assert 0 < at["step"] < REFERENCE_STEPS
    resumed = run_paidvit(["train", "--resume", str(run)])
    assert resumed.returncode == 0, resumed.stderr[-3000:]

    expected = torch.load(reference / "checkpoints" / "last.pt", weights_only=True)
    got = torch.load(run / "checkpoints" / "last.pt", weights_only=True)
    assert got["progress"] == expected["progress"] and got["progress"]["step"] == REFERENCE_STEPS
    for part in ("model", "ema"):
        for name, tensor in expected[part].items():
            assert torch.equal(got[part][name], tensor), f"{part}.{name} differs"
    assert got["optimizer"]["state"].keys() == expected["optimizer"]["state"].keys()
    for key, state in expected["optimizer"]["state"].items():
        assert torch.equal(got["optimizer"]["state"][key]["exp_avg"], state["exp_avg"])
    assert _train_records(run) == _train_records(reference), "same loss at every step"
    resumes = json.loads((run / "run.json").read_text())["resumes"]
    assert [r["step"] for r in resumes] == [at["step"]]


def test_device_augmentation_resumes_exactly(monkeypatch, tmp_path, speedplus_mini):
    """``data.augment_device=cuda`` on a CPU-only machine: the batched torch augmentation
    runs in the training process on every batch, and a run stopped by SIGTERM mid-epoch
    and resumed ends bitwise where an uninterrupted run ends."""
    device_mode = ("--set", "data.augment_device=cuda", "--set", "train.epochs=1", *DETERMINISTIC)
    calls = {"n": 0}
    original = DeviceAugment.__call__

    def counting(self, batch):
        calls["n"] += 1
        assert batch.plain.pending is not None and batch.plain.image.dtype == torch.uint8
        return original(self, batch)

    monkeypatch.setattr(DeviceAugment, "__call__", counting)
    reference = tmp_path / "reference"
    assert main(train_args(speedplus_mini, reference, *device_mode)) == 0
    assert calls["n"] == 6, "one device augmentation per training batch"

    objective = PaidVitObjective.__call__

    def stop_at_third_step(self, model, batch):
        if calls["n"] == 9:
            os.kill(os.getpid(), signal.SIGTERM)
        return objective(self, model, batch)

    run = tmp_path / "stopped"
    with monkeypatch.context() as patch:
        patch.setattr(PaidVitObjective, "__call__", stop_at_third_step)
        assert main(train_args(speedplus_mini, run, *device_mode)) == EXIT_REQUEUE
    assert main(["train", "--resume", str(run)]) == 0
    expected = torch.load(reference / "checkpoints" / "last.pt", weights_only=True)
    got = torch.load(run / "checkpoints" / "last.pt", weights_only=True)
    assert got["progress"] == expected["progress"]
    for name, tensor in expected["model"].items():
        assert torch.equal(got["model"][name], tensor), name
    assert _train_records(run) == _train_records(reference)
