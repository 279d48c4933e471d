"""Running one sweep case: a forked child runs ``paidvit.cli.main`` and is classified.

The parent imports ``paidvit.cli`` (and so torch) but runs no tensor operation before it
forks, so every child starts with fresh thread pools; a child that does not exit within
the case's timeout is killed and counted as a hang.
"""

from __future__ import annotations

import contextlib
import hashlib
import multiprocessing as mp
import os
import re
import shutil
import signal
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

OUTCOMES = ("handled", "traceback", "wrong", "hang", "crash")
"""How a case ends: handled (refused in one line, or its documented behaviour held),
traceback, wrong (a silent wrong result), hang (killed at the timeout), crash (a signal)."""


@dataclass
class Ctx:
    """Where a case runs: the shared world (read-only) and the case's own folder."""

    world: Path
    dir: Path

    @property
    def data(self) -> Path:
        return self.world / "data"

    @property
    def run(self) -> Path:
        return self.world / "run"

    @property
    def ckpt(self) -> Path:
        return self.world / "run" / "checkpoints" / "last.pt"

    def path(self, name: str) -> Path:
        return self.dir / name

    def write(self, name: str, content: str | bytes) -> Path:
        path = self.dir / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, str):
            content = content.encode("utf-8")
        path.write_bytes(content)
        return path

    def fifo(self, name: str) -> Path:
        path = self.dir / name
        path.parent.mkdir(parents=True, exist_ok=True)
        os.mkfifo(path)
        return path

    def copy(self, source: Path, name: str) -> Path:
        target = self.dir / name
        if source.is_dir():
            shutil.copytree(source, target, symlinks=True)
        else:
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
        return target


Check = Callable[[Ctx, "Result"], str | None]


@dataclass
class Case:
    """One fault against one command.

    ``make`` prepares the case's files and returns the arguments; ``expect`` is
    ``"refuse"`` (exit 1 or 2 with one error line) or ``"ok"`` (exit 0, the documented
    behaviour); ``check`` returns a problem or None; ``protect`` names files whose bytes
    must be unchanged afterwards (a user's file, an earlier good output).
    """

    command: str
    fault: str
    name: str
    make: Callable[[Ctx], list[str]]
    expect: str = "refuse"
    check: Check | None = None
    protect: Callable[[Ctx], list[Path]] = lambda ctx: []
    timeout: float = 90.0
    expect_in: str | tuple[str, ...] | None = None
    signal_after: tuple[float, int] | None = None


@dataclass
class Result:
    rc: int | None
    stderr: str
    seconds: float
    outcome: str = ""
    reason: str = ""
    extra: dict = field(default_factory=dict)


def _digest(path: Path) -> str:
    if path.is_dir():
        parts = sorted(str(p.relative_to(path)) + _digest(p) for p in path.rglob("*"))
        return hashlib.sha256("".join(parts).encode()).hexdigest()
    if not path.exists():
        return "missing"
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _child(argv: list[str], cwd: Path, err_path: Path) -> None:
    # a foreground command's SIGINT (a sweep started with `&` inherits it ignored)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    os.chdir(cwd)
    fd = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    out = os.open(cwd / ".stdout", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(out, 1)
    os.dup2(fd, 2)
    sys.stdout = os.fdopen(1, "w", buffering=1)
    sys.stderr = os.fdopen(2, "w", buffering=1)
    try:
        from paidvit.cli import main

        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: BLE001 - the point is to see every escape
        traceback.print_exc()
        rc = 99
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(int(rc or 0))


def _alternatives(expect_in: str | tuple[str, ...]) -> tuple[str, ...]:
    return (expect_in,) if isinstance(expect_in, str) else expect_in


def _classify(case: Case, ctx: Ctx, res: Result, before: dict[Path, str]) -> None:
    changed = [str(p) for p, d in before.items() if _digest(p) != d]
    errors = [ln for ln in res.stderr.splitlines() if ": error: " in ln]
    if case.command == "data check":  # a checker: its refusal is the problem report, exit 1
        report = (ctx.dir / ".stdout").read_text(errors="replace").splitlines()
        if any(re.match(r"[1-9][0-9]* problems?:", ln) for ln in report):
            errors = errors or [" / ".join(ln.strip() for ln in report)]
    if res.rc is None:
        res.outcome, res.reason = "hang", f"no exit in {case.timeout:.0f} s"
    elif "Traceback (most recent call last)" in res.stderr:
        last = res.stderr.strip().splitlines()[-1]
        res.outcome, res.reason = "traceback", last[:200]
    elif res.rc < 0:
        res.outcome, res.reason = "crash", f"killed by signal {-res.rc}"
    elif changed:
        res.outcome, res.reason = "wrong", "changed a protected file: " + ", ".join(changed)
    elif case.expect == "stopped":
        problem = None if res.rc != 0 else "exit 0 after the signal"
        problem = problem or (case.check(ctx, res) if case.check else None)
        res.outcome = "wrong" if problem else "handled"
        res.reason = problem or f"stopped with exit {res.rc}, checkpoint kept"
    elif case.expect == "refuse" and res.rc == 0:
        res.outcome, res.reason = "wrong", "exit 0 on a fault"
    elif (
        case.expect == "refuse"
        and errors
        and case.expect_in
        and not any(name in e for e in errors for name in _alternatives(case.expect_in))
    ):
        res.outcome, res.reason = (
            "wrong",
            f"refused, but not naming {case.expect_in!r}: {errors[0][:160]}",
        )
    elif case.expect == "refuse" and len(errors) != 1:
        res.outcome = "wrong" if not errors else "handled"
        res.reason = f"exit {res.rc} with {len(errors)} error lines: {res.stderr[-200:]!r}"
    elif case.expect == "ok" and res.rc != 0:
        res.outcome, res.reason = "wrong", f"exit {res.rc}: {(errors or [''])[-1][:200]}"
    else:
        problem = case.check(ctx, res) if case.check else None
        res.outcome = "wrong" if problem else "handled"
        res.reason = problem or (errors[0][:200] if errors else "as documented")


def run_case(case: Case, world: Path, folder: Path) -> Result:
    """Prepare, fork, wait (killing at the timeout), classify."""
    folder.mkdir(parents=True, exist_ok=True)
    ctx = Ctx(world=world, dir=folder)
    argv = case.make(ctx)
    before = {p: _digest(p) for p in case.protect(ctx)}
    err_path = folder / ".stderr"
    start = time.monotonic()
    proc = mp.get_context("fork").Process(target=_child, args=(argv, folder, err_path))
    proc.start()
    if case.signal_after is not None:
        delay, signum = case.signal_after
        proc.join(delay)
        if proc.is_alive():
            os.kill(proc.pid, signum)
    proc.join(case.timeout)
    if proc.is_alive():
        proc.kill()
        proc.join()
        rc = None
    else:
        rc = proc.exitcode
    res = Result(
        rc=rc, stderr=err_path.read_text(errors="replace"), seconds=time.monotonic() - start
    )
    _classify(case, ctx, res, before)
    holder = folder / "holder.pid"  # a helper process the case started (a lock holder)
    if holder.exists():
        with contextlib.suppress(ProcessLookupError):
            os.kill(int(holder.read_text()), 9)
    return res
