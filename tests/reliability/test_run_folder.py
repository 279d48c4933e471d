"""Run folders: torn files tolerated, failed checkpoint writes survived, nothing foreign removed."""

from __future__ import annotations

import json
import shutil

import pytest

from paidvit.cli import main
from paidvit.files import MANIFEST_NAME
from paidvit.train.checkpoint import load_checkpoint
from paidvit.train.run_dir import read_metrics
from tests.reliability.conftest import fill, one_line_error
from tests.train.conftest import train_args


def _events(run, event):
    return [r for r in read_metrics(run)[0] if r["event"] == event]


@pytest.fixture(scope="module")
def trained(speedplus_mini, tmp_path_factory):
    """A finished one-epoch run of the tiny config (6 steps, checkpoints at 2, 4, 6)."""
    run = tmp_path_factory.mktemp("trained") / "run"
    assert main(train_args(speedplus_mini, run, "--set", "train.epochs=1")) == 0
    return run


@pytest.fixture
def run_copy(trained, tmp_path):
    shutil.copytree(trained, tmp_path / "run")
    return tmp_path / "run"


def test_a_torn_last_metrics_line_is_dropped_on_resume(run_copy, caplog):
    with open(run_copy / "metrics.jsonl", "a") as f:
        f.write('{"event": "train", "step": 7, "lo')  # killed mid-write
    assert read_metrics(run_copy)[1] == 1  # readers skip it
    assert main(["train", "--resume", str(run_copy), "--set", "train.epochs=2"]) == 0
    records, bad = read_metrics(run_copy)
    assert bad == 0 and records[-1]["event"] == "end" and records[-1]["step"] == 12
    assert "dropped 1 malformed line" in caplog.text


def test_an_unreadable_run_json_is_kept_aside_and_the_resume_goes_on(run_copy):
    (run_copy / "run.json").write_text('{"command": ["paidvit", "tr')
    assert main(["train", "--resume", str(run_copy), "--set", "train.epochs=2"]) == 0
    assert (run_copy / "run.json.unreadable").read_text().startswith('{"command"')
    info = json.loads((run_copy / "run.json").read_text())
    assert info["previous_run_json"] == "run.json.unreadable" and len(info["resumes"]) == 1


def test_a_killed_checkpoint_writes_temporary_file_is_removed_at_the_next_start(run_copy):
    leftover = run_copy / "checkpoints" / ".last.pt.tmp-999999-0"
    leftover.write_bytes(b"half a checkpoint")
    assert main(["train", "--resume", str(run_copy), "--set", "train.epochs=2"]) == 0
    assert sorted(p.name for p in (run_copy / "checkpoints").iterdir()) == ["best.pt", "last.pt"]


def test_a_full_disk_fails_every_checkpoint_write_and_training_goes_on(
    tmpfs, speedplus_mini, caplog
):
    """A real full disk (no checkpoint fits on 1 MiB): torch.save's RuntimeError is caught,
    the reason logged, training ends normally (docs/training.md, Faults)."""
    disk = tmpfs("1m")
    assert main(train_args(speedplus_mini, disk / "run", "--set", "train.epochs=1")) == 0
    failed = _events(disk / "run", "checkpoint_failed")
    assert [r["step"] for r in failed] == [2, 4, 6, 6, 6]  # steps 2, 4, epoch end, last + best
    assert all("no space left on device" in r["error"] for r in failed)
    assert "training goes on" in caplog.text and _events(disk / "run", "end")
    assert not (disk / "run" / "checkpoints" / "last.pt").exists()
    assert [p.name for p in (disk / "run" / "checkpoints").iterdir()] == []  # no temporaries


def test_a_restart_removes_only_what_the_failed_run_wrote(tmp_path, speedplus_mini, monkeypatch):
    run = tmp_path / "run"
    from paidvit.train import trainer

    def no_checkpoints(self, best=False):
        return None

    monkeypatch.setattr(trainer.Trainer, "save", no_checkpoints)  # a run that never checkpoints
    assert main(train_args(speedplus_mini, run, "--set", "train.max_steps=1")) == 0
    monkeypatch.undo()
    (run / "notes.txt").write_text("mine")
    (run / "tb" / "my_plot.png").write_bytes(b"png")
    assert main(train_args(speedplus_mini, run, "--set", "train.max_steps=1")) == 0
    assert (run / "notes.txt").read_text() == "mine" and (run / "tb" / "my_plot.png").exists()
    assert len(list((run / "tb").glob("events.out.tfevents.*"))) == 1  # the old one removed
    assert json.loads((run / MANIFEST_NAME).read_text())["tool"] == "train"


def test_a_foreign_folder_is_refused_and_left_alone(capsys, tmp_path, speedplus_mini):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "thesis.tex").write_text("years of work")
    one_line_error(capsys, train_args(speedplus_mini, tmp_path / "run"), "not empty")
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["thesis.tex"]


def test_a_checkpoint_of_a_finished_run_still_loads(trained):
    assert load_checkpoint(trained)["progress"]["step"] == 6


def test_a_failed_metrics_append_is_logged_once_and_the_next_line_starts_clean(tmp_path, caplog):
    from paidvit.train.run_dir import MetricsLog, RunDir

    log = MetricsLog(RunDir(tmp_path), enabled=True)
    log.log("train", 1, loss=1.0)
    real = log._file

    class Full:
        def write(self, text):
            real.write(text[:7])  # a partial line reaches the disk, then ENOSPC
            raise OSError(28, "No space left on device")

        def flush(self):
            real.flush()

    log._file = Full()
    log.log("train", 2, loss=2.0)
    log.log("train", 3, loss=3.0)
    log._file = real
    log.log("train", 4, loss=4.0)
    log.close()
    records, bad = read_metrics(tmp_path)
    assert [r["step"] for r in records] == [1, 4] and bad == 2  # two torn fragments
    assert caplog.text.count("cannot write (no space left on device)") == 1


def test_tensorboard_on_a_full_disk_stops_quietly_and_training_logs_go_on(tmpfs, caplog, capfd):
    """TensorBoard's writer thread fails on a full disk and re-raises at the next
    add_scalar: one line, no thread traceback, metrics.jsonl unaffected once space is back."""
    from paidvit.train.run_dir import MetricsLog, RunDir

    disk = tmpfs("64k")
    log = MetricsLog(RunDir(disk), enabled=True)
    log.log("train", 1, loss=1.0)
    fill(disk)
    for step in range(2, 400):  # TensorBoard's queue (10 events) makes its thread write
        log.log("train", step, loss=float(step))
    (disk / "filler").unlink()
    log.log("train", 400, loss=4.0)
    log.close()
    assert (
        "no more TensorBoard scalars" in caplog.text and "Traceback" not in capfd.readouterr().err
    )
    assert read_metrics(disk)[0][-1]["step"] == 400


def test_tensorboard_on_a_disk_full_from_the_start_is_one_line(tmpfs, caplog, capfd):
    """The writer flushes its first event in its constructor: on a disk already full that
    raised through ``train`` (a traceback, found by the sweep); now one line, no scalars."""
    from paidvit.train.run_dir import MetricsLog, RunDir

    disk = tmpfs("64k", full=True)
    log = MetricsLog(RunDir(disk), enabled=True)
    log.log("train", 1, loss=1.0)
    log.close()
    assert "no TensorBoard scalars in this run" in caplog.text
    assert "Traceback" not in capfd.readouterr().err
