"""The sweep's catalogue: every command × the arguments it takes, the files it reads and
the places it writes. Each builder returns :class:`~sweep.runner.Case` objects."""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

from sweep.runner import Case, Ctx
from sweep.world import TINY, fast_sets

TRAIN_LABELS = "synthetic/train.json"
TEST_LABELS = "lightbox/test.json"


def _first_image(root: Path, labels: str) -> tuple[Path, Path]:
    entry = json.loads((root / labels).read_text())[0]
    domain = labels.split("/")[0]
    image = root / domain / "images" / entry["filename"]
    return image, root / domain / "masks" / (Path(entry["filename"]).stem + ".png")


def faulty_root(ctx: Ctx, kind: str, mutate, labels: str = TRAIN_LABELS) -> Path:
    """A copy of the world's root with one fault: in a label file, camera.json, the
    first image of ``labels`` or its mask."""
    root = ctx.copy(ctx.data, "data")
    image, mask = _first_image(root, labels)
    target = {"labels": root / labels, "camera": root / "camera.json",
              "image": image, "mask": mask}[kind]  # fmt: skip
    mutate(target)
    return root


def _no_marker(ctx: Ctx, res) -> str | None:
    return "a pickled payload ran" if (ctx.dir / "PWNED").exists() else None


class _Payload:
    def __reduce__(self):
        return (os.system, ("touch PWNED",))


def _bad_checkpoints(ctx: Ctx) -> dict[str, Path]:
    """Checkpoint faults written as files (made in the world by ``world_ckpts``)."""
    return {p.stem: p for p in sorted((ctx.world / "ckpts").glob("*.pt"))}


CKPT_FAULTS = [
    "truncated", "zero-bytes", "random-bytes", "text", "nan-weights", "missing-keys",
    "unexpected-keys", "wrong-shapes", "no-config", "pickle-payload",
]  # fmt: skip
"""Faulty checkpoints (``WORLD/ckpts/NAME.pt``, written by :func:`write_bad_checkpoints`)."""


def write_bad_checkpoints(world: Path) -> None:
    """Runs in a subprocess of the world builder (torch operations)."""
    import torch

    good = world / "run" / "checkpoints" / "last.pt"
    out = world / "ckpts"
    out.mkdir(exist_ok=True)
    data = good.read_bytes()
    (out / "truncated.pt").write_bytes(data[: len(data) // 2])
    (out / "zero-bytes.pt").write_bytes(b"")
    (out / "random-bytes.pt").write_bytes(os.urandom(4096))
    (out / "text.pt").write_text("this is not a checkpoint\n")
    for name, edit in _ckpt_edits().items():
        ckpt = torch.load(good, weights_only=False, map_location="cpu")
        edit(ckpt)
        torch.save(ckpt, out / f"{name}.pt")
    with open(out / "pickle-payload.pt", "wb") as f:
        pickle.dump({"model": _Payload()}, f)


def _ckpt_edits() -> dict[str, Callable[[dict], None]]:
    def nan(ckpt):
        for key in ("model", "ema"):
            name = next(iter(ckpt[key]))
            ckpt[key][name] = ckpt[key][name] * float("nan")

    def missing(ckpt):
        for key in ("model", "ema"):
            ckpt[key].pop(next(iter(ckpt[key])))

    def unexpected(ckpt):
        for key in ("model", "ema"):
            ckpt[key]["extra.weight"] = next(iter(ckpt[key].values()))

    def shapes(ckpt):
        for key in ("model", "ema"):
            name = [k for k, v in ckpt[key].items() if v.ndim == 2][0]
            ckpt[key][name] = ckpt[key][name][:, :1].clone()

    return {"nan-weights": nan, "missing-keys": missing, "unexpected-keys": unexpected,
            "wrong-shapes": shapes, "no-config": lambda c: c.pop("config")}  # fmt: skip


def ckpt_cases(command: str, argv: Callable[[Ctx, str], list[str]]) -> Iterator[Case]:
    """Every checkpoint fault, plus missing / folder / FIFO, against one command."""
    yield Case(command, "path", "checkpoint missing", lambda c: argv(c, str(c.path("none.pt"))))
    yield Case(
        command, "path", "checkpoint: an empty folder", lambda c: argv(c, str(_mkdir(c, "empty")))
    )
    yield Case(command, "path", "checkpoint: a FIFO", lambda c: argv(c, str(c.fifo("f.pt"))))
    for name in CKPT_FAULTS:
        check = _no_marker if name == "pickle-payload" else None
        yield Case(
            command,
            "checkpoint",
            f"checkpoint: {name}",
            lambda c, n=name: argv(c, str(c.world / "ckpts" / f"{n}.pt")),
            check=check,
            expect_in=f"{name}.pt",
        )


def _mkdir(ctx: Ctx, name: str) -> Path:
    path = ctx.path(name)
    path.mkdir(parents=True, exist_ok=True)
    return path


def out_cases(
    command: str,
    argv: Callable[[Ctx, str], list[str]],
    *,
    is_dir: bool,
    suffix: str = "",
    tmpfs: Callable[[Ctx], Path] | None = None,
    shared_dir: bool = False,
) -> Iterator[Case]:
    """Output-path faults: a file or folder in the way, a parent that is a file, a
    non-empty foreign folder, a full disk (``tmpfs`` gives a full filesystem's folder).

    ``shared_dir``: the command documents writing its own files into an existing folder
    (evaluate, score, report, predict): the user's files there must survive, exit 0.
    """
    if is_dir:
        yield Case(command, "output", "--out is an existing file",
                   lambda c: argv(c, str(c.write("out", "user data\n"))),
                   protect=lambda c: [c.path("out")])  # fmt: skip
        yield Case(command, "documented" if shared_dir else "output",
                   "--out is a non-empty folder of the user's",
                   lambda c: argv(c, str(c.write("out/notes.txt", "keep me\n").parent)),
                   protect=lambda c: [c.path("out/notes.txt")],
                   expect="ok" if shared_dir else "refuse")  # fmt: skip
    else:
        yield Case(
            command,
            "output",
            "--out is an existing folder",
            lambda c: argv(c, str(_mkdir(c, f"out{suffix}"))),
        )
    yield Case(command, "output", "--out under a regular file",
               lambda c: argv(c, str(c.write("afile", "x\n") / f"out{suffix}")),
               protect=lambda c: [c.path("afile")])  # fmt: skip
    if tmpfs is not None:
        yield Case(
            command,
            "output",
            "--out on a full disk",
            lambda c: argv(c, str(tmpfs(c) / f"out{suffix}")),
            timeout=180,
        )


def _fill(folder: Path) -> None:
    """Write into ``folder`` until its file system has no byte left (unbuffered: a
    buffered close would fail on the last flush)."""
    for name, chunk in (("filler", 65536), ("filler2", 1)):
        with open(folder / name, "wb", buffering=0) as f:
            with contextlib.suppress(OSError):
                while True:
                    f.write(b"\0" * chunk)


class FullDisk:
    """Folders on the sweep's small tmpfs, one per case, filled up before the case runs
    (``keep`` files are copied in first: an earlier good output that must survive)."""

    def __init__(self, mount: Path) -> None:
        self.mount = mount

    def folder(self, ctx: Ctx) -> Path:
        return self.mount / ctx.dir.name

    def __call__(self, ctx: Ctx, keep: tuple[Path, ...] | list[Path] = ()) -> Path:
        folder = self.folder(ctx)
        folder.mkdir(parents=True, exist_ok=True)
        for path in keep:
            shutil.copy2(path, folder / path.name)
        _fill(folder)
        return folder


def count_cases(
    command: str,
    option: str,
    argv: Callable[[str], list[str]],
    values=("0", "-1", "1000000000", "nan", "abc", "1_0", ""),
) -> Iterator[Case]:
    """A count or number option given values outside its range."""
    for value in values:
        yield Case(
            command, "value", f"{option} {value!r}", lambda c, v=value: argv(v), expect_in=option
        )


def train_args(
    ctx: Ctx, root: Path | None = None, *extra: str, out: str | None = None
) -> list[str]:
    root = root or ctx.data
    return ["train", "--config", str(TINY), "--data", str(root), "--out",
            str(out or ctx.path("run")), *fast_sets(), *extra]  # fmt: skip
