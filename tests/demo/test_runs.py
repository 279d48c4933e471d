"""Run-folder states and config comparison (train, resume, reuse or refuse)."""

from __future__ import annotations

import json

import pytest

from paidvit.config import load_config
from paidvit.demo.runs import config_difference, run_state, train_or_resume
from paidvit.errors import UserError


def _run_folder(tmp_path, records, checkpoint=True):
    (tmp_path / "checkpoints").mkdir(parents=True)
    if checkpoint:
        (tmp_path / "checkpoints" / "last.pt").write_bytes(b"")
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    return tmp_path


def test_run_states(tmp_path):
    assert run_state(tmp_path / "absent") == "new"
    assert run_state(_run_folder(tmp_path / "a", [], checkpoint=False)) == "new"
    assert run_state(_run_folder(tmp_path / "b", [{"event": "train", "step": 5}])) == "partial"
    stopped = [{"event": "end", "step": 5, "interrupted": True}]
    assert run_state(_run_folder(tmp_path / "c", stopped)) == "partial"
    done = [{"event": "end", "step": 5, "interrupted": False}]
    assert run_state(_run_folder(tmp_path / "d", done)) == "finished"


def test_config_difference_names_the_first_differing_key():
    a = load_config(None, ["train.max_steps=10", "data.root=/x"])
    assert config_difference(a, load_config(None, ["train.max_steps=10", "data.root=/y"])) is None
    diff = config_difference(a, load_config(None, ["train.max_steps=20"]))
    assert diff == "train.max_steps: 10 → 20"


def test_a_finished_run_of_another_config_is_refused(tmp_path):
    cfg = load_config(None, ["train.max_steps=10"])
    run = _run_folder(tmp_path / "run", [{"event": "end", "step": 10, "interrupted": False}])
    (run / "config.yaml").write_text("train: {max_steps: 20}\n")
    with pytest.raises(UserError, match=r"train\.max_steps: 20 → 10"):
        train_or_resume(cfg, run)
    (run / "config.yaml").write_text("train: {max_steps: 10}\n")
    assert train_or_resume(cfg, run) == "reused"


def test_a_signal_stopped_demo_exits_75_with_one_line(tmp_path, monkeypatch, capsys):
    from types import SimpleNamespace

    import paidvit.train
    from paidvit.cli import main

    stopped = SimpleNamespace(interrupted=True, progress=SimpleNamespace(step=1))
    monkeypatch.setattr(paidvit.train, "train", lambda cfg, run_dir, **kw: stopped)
    argv = ["demo", "--smoke", "--out", str(tmp_path), "--workers", "1", "--no-progress"]
    assert main(argv) == 75
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "at step 1" in err[0] and "run the same command again" in err[0]
