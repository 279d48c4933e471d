"""The lab's calibration: which torch thread counts it times, and that it keeps the faster."""

from __future__ import annotations

import pytest
import torch

from paidvit.config import load_config
from paidvit.demo import calibrate
from paidvit.train import runtime


@pytest.fixture
def two_cores(monkeypatch):
    monkeypatch.setattr(runtime, "available_cores", lambda: 2)


@pytest.mark.parametrize(
    "overrides, expected",
    [
        (["data.num_workers=1"], [1, 2]),  # the cores the worker leaves, and all
        (["data.num_workers=0"], [2]),  # the same count once
        (["data.num_workers=5"], [1, 2]),  # never below one thread
        (["data.num_workers=1", "train.cpu_threads=3"], [3]),  # an explicit count is kept
    ],
)
def test_thread_candidates(two_cores, overrides, expected):
    assert calibrate.thread_candidates(load_config(None, overrides)) == expected


def test_fastest_threads_keeps_the_faster_count(two_cores, monkeypatch):
    rate = {1: 0.5, 2: 0.3}
    timed: list[int] = []

    def fake_seconds_per_step(cfg, root):
        timed.append(torch.get_num_threads())
        return rate[torch.get_num_threads()]

    monkeypatch.setattr(calibrate, "seconds_per_step", fake_seconds_per_step)
    before = torch.get_num_threads()
    try:
        cfg = load_config(None, ["data.num_workers=1"])
        assert calibrate.fastest_threads(cfg, root=None) == (2, 0.3)
        assert timed == [1, 2] and torch.get_num_threads() == 2
        rate.update({1: 0.2})
        assert calibrate.fastest_threads(cfg, root=None) == (1, 0.2)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
