"""One writer per run folder: a second one is refused naming the holder; stale locks never block."""

from __future__ import annotations

import errno
import fcntl
import json
import os
import platform
import subprocess
import sys
import textwrap

import pytest

from paidvit.cli import main
from paidvit.errors import UserError
from paidvit.files import FolderLock
from paidvit.files.lock import LOCK_NAME
from paidvit.train.distributed import DistEnv
from paidvit.train.loop import _prepare_run_dir
from paidvit.train.run_dir import RunDir
from tests.reliability.conftest import one_line_error
from tests.train.conftest import subprocess_env, train_args

HOLD = textwrap.dedent(
    """
    import sys, time
    from paidvit.files import FolderLock
    lock = FolderLock(sys.argv[1], "run folder").acquire()
    print("held", flush=True)
    time.sleep(60)
    """
)


@pytest.fixture
def holder(tmp_path):
    """A separate process holding ``tmp_path/run``'s lock (killed at the end)."""
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(tmp_path / "run")], stdout=subprocess.PIPE,
        env=subprocess_env(), text=True,
    )  # fmt: skip
    assert proc.stdout.readline().strip() == "held"
    yield proc
    proc.kill()
    proc.wait()


def test_a_second_lock_in_the_same_process_is_refused_and_release_cleans_up(tmp_path):
    first = FolderLock(tmp_path / "run", "run folder").acquire()
    holder = json.loads((tmp_path / "run" / LOCK_NAME).read_text())
    assert holder["pid"] == os.getpid() and holder["host"] == platform.node()
    with pytest.raises(UserError, match=rf"run folder in use by pid {os.getpid()} on "):
        FolderLock(tmp_path / "run", "run folder").acquire()
    first.release()
    assert not (tmp_path / "run" / LOCK_NAME).exists()
    with FolderLock(tmp_path / "run"):
        pass


def test_train_into_a_held_run_folder_names_the_holder(capsys, tmp_path, holder, speedplus_mini):
    line = one_line_error(
        capsys, train_args(speedplus_mini, tmp_path / "run"), f"pid {holder.pid} on "
    )
    assert "run folder in use" in line and platform.node() in line
    assert sorted(os.listdir(tmp_path / "run")) == [LOCK_NAME], "nothing touched"


def test_resume_of_a_held_run_is_refused(capsys, tmp_path, holder):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "last.pt").write_bytes(b"x")
    (run / "config.yaml").write_text("train:\n  epochs: 1\n")
    one_line_error(capsys, ["train", "--resume", str(run), "--data", str(tmp_path)],
                   f"pid {holder.pid}")  # fmt: skip


def test_the_lock_of_a_killed_process_does_not_block(tmp_path, holder):
    holder.kill()
    holder.wait()
    stale = json.loads((tmp_path / "run" / LOCK_NAME).read_text())
    assert stale["pid"] == holder.pid  # the file is still there, its flock is gone
    with FolderLock(tmp_path / "run") as lock:
        assert lock.held


@pytest.fixture
def no_flock(monkeypatch):
    """A file system without flock (some Lustre/NFS mounts): the lock file's content decides."""

    def flock(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", flock)


def _lock_file(folder, **holder):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / LOCK_NAME).write_text(json.dumps(holder))


def test_without_flock_a_dead_pid_on_this_host_is_stale(tmp_path, no_flock):
    _lock_file(tmp_path / "run", pid=999_999_999, host=platform.node())
    with FolderLock(tmp_path / "run") as lock:
        assert lock.held


def test_without_flock_a_live_or_remote_holder_refuses(tmp_path, no_flock, monkeypatch):
    monkeypatch.delenv("SLURM_JOB_ID", raising=False)
    _lock_file(tmp_path / "a", pid=1, host=platform.node())  # pid 1 is alive
    with pytest.raises(UserError, match="in use by pid 1 on"):
        FolderLock(tmp_path / "a").acquire()
    _lock_file(tmp_path / "b", pid=999_999_999, host="another-node")
    with pytest.raises(UserError, match="pid 999999999 on another-node"):
        FolderLock(tmp_path / "b").acquire()


def test_without_flock_a_requeued_slurm_job_takes_its_own_lock_over(
    tmp_path, no_flock, monkeypatch
):
    _lock_file(tmp_path / "run", pid=1, host="node-before-requeue", slurm_job_id="4242")
    monkeypatch.setenv("SLURM_JOB_ID", "4242")
    with FolderLock(tmp_path / "run") as lock:
        assert lock.held


def test_only_rank_0_takes_the_lock(tmp_path, holder, monkeypatch):
    """Rank 1 neither locks nor checks; it takes rank 0's verdict (broadcast)."""
    from paidvit.train import loop

    monkeypatch.setattr(loop, "broadcast_object", lambda env, obj: obj)
    env = DistEnv(rank=1, world_size=2)
    assert _prepare_run_dir(env, RunDir(tmp_path / "run"), resume=False) is None
    with pytest.raises(UserError, match=f"pid {holder.pid}"):
        _prepare_run_dir(DistEnv(), RunDir(tmp_path / "run"), resume=False)


def test_a_folder_the_lock_created_is_removed_when_nothing_was_written(tmp_path):
    from paidvit.files import Manifest

    with FolderLock(tmp_path / "new"):
        Manifest.claim(tmp_path / "new", "train")  # a command that then failed at its start
    assert not (tmp_path / "new").exists()
    with FolderLock(tmp_path / "used"):
        (tmp_path / "used" / "config.yaml").write_text("x")
    assert sorted(os.listdir(tmp_path / "used")) == ["config.yaml"]
    (tmp_path / "mine").mkdir()
    with FolderLock(tmp_path / "mine"):
        pass
    assert (tmp_path / "mine").is_dir(), "a folder it did not create stays"


def test_two_real_trainings_of_one_run_folder(capsys, tmp_path, speedplus_mini):
    """The issue's case end to end: a second `train --out SAME` and a `--resume` while the
    first runs are refused naming it; after a SIGKILL of the first, --resume continues."""
    import signal
    import time

    run = tmp_path / "run"
    first = subprocess.Popen(
        [sys.executable, "-m", "paidvit", *train_args(speedplus_mini, run, "--set",
                                                     "train.epochs=200")],
        env=subprocess_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 240
        while not (run / "checkpoints" / "last.pt").exists():
            assert first.poll() is None and time.monotonic() < deadline, "first run never started"
            time.sleep(0.5)
        one_line_error(capsys, train_args(speedplus_mini, run), f"pid {first.pid} on ")
        one_line_error(capsys, ["train", "--resume", str(run)], f"pid {first.pid} on ")
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    assert (run / LOCK_NAME).exists()  # left by the killed run: stale, not blocking
    assert main(["train", "--resume", str(run), "--set", "train.max_steps=1"]) == 0
    assert not (run / LOCK_NAME).exists()
