"""The renderer pool survives a dying process and gives up with one line after repeated deaths."""

from __future__ import annotations

import logging

import pytest

from paidvit.errors import UserError
from paidvit.synth.dataset import MAX_POOL_RESTARTS, pool_results
from tests.synth.crashers import square_or_die


def test_a_dead_process_is_replaced_and_every_result_comes_back_in_order(tmp_path, caplog):
    flag = str(tmp_path / "died-once")
    tasks = [(i, flag if i == 7 else None) for i in range(24)]
    with caplog.at_level(logging.WARNING, logger="paidvit.synth.dataset"):
        results = list(pool_results(square_or_die, tasks, workers=2))
    assert results == [i * i for i in range(24)]
    assert (tmp_path / "died-once").exists()
    assert any("renderer process died" in r.message for r in caplog.records)


def test_repeated_deaths_end_in_one_user_error():
    tasks = [(0, None), (1, "always"), (2, None)]
    with pytest.raises(UserError, match=f"died {MAX_POOL_RESTARTS + 1} times"):
        list(pool_results(square_or_die, tasks, workers=1))
