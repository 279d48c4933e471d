"""Fault counters, stop signals, run-folder logs and the world-of-one collectives."""

from __future__ import annotations

import json
import os
import signal

import pytest
import torch
from torch import nn

from paidvit.train.checkpoint import TrainProgress
from paidvit.train.distributed import (
    DistEnv,
    all_gather_objects,
    all_reduce_sum,
    state_digest,
    weights_in_sync,
)
from paidvit.train.faults import NonFiniteGuard, StopRequest, TrainingDiverged
from paidvit.train.run_dir import MetricsLog, RunDir, write_run_info


def test_nonfinite_guard_counts_and_stops_after_too_many_in_a_row():
    progress = TrainProgress(step=10)
    guard = NonFiniteGuard(progress, max_in_row=3, last_good=lambda: "RUN/last.pt (step 8)")
    guard.record(False, float("nan"))
    guard.record(False, float("inf"))
    guard.record(True, 1.0)
    assert (progress.nonfinite_total, progress.nonfinite_in_row) == (2, 0)
    guard.record(False, float("nan"))
    guard.record(False, float("nan"))
    with pytest.raises(TrainingDiverged, match=r"3 non-finite steps in a row.*step 8\)"):
        guard.record(False, float("nan"))
    assert progress.nonfinite_total == 5


def test_stop_request_records_the_signal_and_restores_the_handler():
    before = signal.getsignal(signal.SIGUSR1)
    stop = StopRequest()
    assert stop.requested is None
    os.kill(os.getpid(), signal.SIGUSR1)
    assert stop.requested == signal.SIGUSR1
    stop.close()
    assert signal.getsignal(signal.SIGUSR1) is before


def _records(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_metrics_log_drops_the_redone_stretch_on_resume(tmp_path):
    run = RunDir(tmp_path / "run")
    write_run_info(run, "train: {}\n", world_size=2, git_sha="abc", resumed_step=None)
    log = MetricsLog(run, enabled=True)
    for step in range(1, 6):
        log.log("train", step, loss=1.0 / step, lr=0.1)
    log.log("val", 5, split="synthetic/validation", score_mean=float("nan"))
    log.close()
    assert run.config.read_text() == "train: {}\n"
    assert any(run.tensorboard.iterdir())
    write_run_info(run, "ignored", world_size=1, git_sha="def", resumed_step=3)
    log = MetricsLog(run, enabled=True, resume_step=3)
    log.log("train", 4, loss=0.0)
    log.close()
    assert [(r["event"], r["step"]) for r in _records(run.metrics)] == [
        ("train", 1), ("train", 2), ("train", 3), ("train", 4)
    ]  # fmt: skip
    info = json.loads(run.run_json.read_text())
    assert info["world_size"] == 2 and info["git_sha"] == "abc"
    assert [(r["step"], r["world_size"]) for r in info["resumes"]] == [(3, 1)]
    assert run.config.read_text() == "train: {}\n", "a resume keeps the original config file"


def test_metrics_log_is_inert_off_rank_zero(tmp_path):
    run = RunDir(tmp_path)
    log = MetricsLog(run, enabled=False)
    log.log("train", 1, loss=1.0)
    log.close()
    assert not run.metrics.exists() and not run.tensorboard.exists()


def test_world_of_one_collectives_and_weight_digests():
    env = DistEnv()
    x = torch.tensor([1.0, 2.0])
    assert torch.equal(all_reduce_sum(env, x), x)
    assert all_gather_objects(env, {"a": 1}) == [{"a": 1}]
    a, b = nn.Linear(3, 3), nn.Linear(3, 3)
    b.load_state_dict(a.state_dict())
    assert state_digest(a) == state_digest(b)
    with torch.no_grad():
        b.bias[0] = torch.nextafter(b.bias[0], torch.tensor(1.0))  # one ulp
    assert state_digest(a) != state_digest(b)
    assert weights_in_sync(env, a) == [state_digest(a)]
