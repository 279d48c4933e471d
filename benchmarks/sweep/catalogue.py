"""Every command's cases (see :mod:`sweep.cases` for the builders)."""

from __future__ import annotations

import json
import signal
from collections.abc import Iterator
from pathlib import Path

from sweep.cases import (
    TEST_LABELS,
    count_cases,
    faulty_root,
    out_cases,
    train_args,
)  # fmt: skip
from sweep.faults import CAMERA_FAULTS, IMAGE_FAULTS, LABEL_FAULTS, MASK_FAULTS
from sweep.runner import Case, Ctx
from sweep.world import TINY

YAML_FAULTS = [
    ("YAML syntax error", "model: [unclosed\n"),
    ("unknown key", "model:\n  no_such_key: 1\n"),
    ("wrong type", "train:\n  epochs: many\n"),
    (
        "billion laughs",
        "a: &a [x, x, x, x, x, x, x, x, x]\n"
        + "".join(
            f"{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, "
            f"*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, "
            f"*{chr(97 + i)}]\n"
            for i in range(8)
        ),
    ),
    ("_base_ outside configs/", "_base_: /etc/passwd\n"),
    ("_base_ cycle", "_base_: self.yaml\n"),
    ("interpolation to a missing key", "train:\n  epochs: ${no.such.key}\n"),
    ("python tag", "train: !!python/object/apply:os.system ['touch PWNED']\n"),
    ("deeply nested", "a: " + "[" * 5000 + "]" * 5000 + "\n"),
    ("a list, not a mapping", "- 1\n- 2\n"),
    ("epochs -5", f"_base_: {TINY}\ntrain:\n  epochs: -5\n"),
    ("batch size 0", f"_base_: {TINY}\ntrain:\n  batch_size: 0\n"),
    ("base_lr .nan", f"_base_: {TINY}\ntrain:\n  base_lr: .nan\n"),
    ("eval.domains bogus", f"_base_: {TINY}\neval:\n  domains: [bogus]\n"),
    (
        "interpolation to a missing key (on top of tiny)",
        f"_base_: {TINY}\nloss:\n  mask: ${{no.such.key}}\n",
    ),
]


def _yaml(ctx: Ctx, text: str) -> Path:
    path = ctx.write("self.yaml", text)
    return path


def _root_faults(command: str, argv, kinds=("labels", "camera", "image", "mask"),
                 labels: str = "synthetic/train.json", expect_ok=()) -> Iterator[Case]:  # fmt: skip
    table = {"labels": LABEL_FAULTS, "camera": CAMERA_FAULTS, "image": IMAGE_FAULTS,
             "mask": MASK_FAULTS}  # fmt: skip
    for kind in kinds:
        for name, mutate in table[kind]:
            expect = "ok" if name in expect_ok else "refuse"
            yield Case(command, "input file", name,
                       lambda c, k=kind, m=mutate: argv(c, faulty_root(c, k, m, labels)),
                       expect=expect, timeout=120, expect_in=_names(kind, labels))  # fmt: skip


def _names(kind: str, labels: str) -> str | tuple[str, ...]:
    """What the error line of a fault in ``kind`` must name."""
    return {"labels": (Path(labels).name, "entry 0", "img000001"), "camera": "camera.json",
            "image": "img000", "mask": ("mask", "img000")}[kind]  # fmt: skip


def synth_cases(full) -> Iterator[Case]:
    def synth(c: Ctx, out: str, *extra: str) -> list[str]:
        return ["synth", out, "--train", "2", "--val", "1", "--lightbox", "1", "--sunlamp", "1",
                "--size", "64x40", "--quiet", "--no-sheet", *extra]  # fmt: skip

    yield from out_cases("synth", synth, is_dir=True, tmpfs=full)
    for opt in ("--train", "--val", "--lightbox", "--sunlamp", "--workers", "--seed"):
        big = str(2**64) if opt == "--seed" else "1000000000"
        yield from count_cases("synth", opt, lambda v, o=opt: synth(None, "out", o, v),
                               values=("-1", big, "abc", "1_0", "nan"))  # fmt: skip
    for size in ("0x0", "64", "99999x99999", "64x-40", "ax b", "64.5x40"):
        yield Case(
            "synth", "value", f"--size {size}", lambda c, s=size: synth(c, "out", "--size", s)
        )
    yield Case("synth", "data loss", "--overwrite on a real SPEED+ root (files synth never wrote)",
               lambda c: synth(c, str(_foreign_root(c)), "--overwrite"),
               protect=lambda c: [c.path("speedplus/synthetic/train.json"),
                                  c.path("speedplus/synthetic/images/a.jpg")])  # fmt: skip
    yield Case(
        "synth",
        "documented",
        "--overwrite of its own dataset",
        lambda c: synth(c, str(_own_dataset(c)), "--overwrite"),
        expect="ok",
    )
    yield Case("synth sheet", "path", "root missing", lambda c: ["synth", "sheet", "nope"])
    yield Case("synth sheet", "path", "root without camera.json",
               lambda c: ["synth", "sheet", str(c.write("x/readme", "x").parent)])  # fmt: skip
    for opt, v in (("--n", "0"), ("--n", "100000000"), ("--width", "0"), ("--width", "1000000")):
        yield Case("synth sheet", "value", f"{opt} {v}",
                   lambda c, o=opt, v=v: ["synth", "sheet", str(c.data), "--out",
                                          str(c.path("s.png")), o, v])  # fmt: skip
    yield Case(
        "synth sheet",
        "output",
        "--out .gif",
        lambda c: ["synth", "sheet", str(c.data), "--out", str(c.path("s.gif"))],
    )


def _foreign_root(c: Ctx) -> Path:
    root = c.copy(c.data / "camera.json", "speedplus/camera.json").parent
    c.write("speedplus/synthetic/train.json", "[]")
    c.write("speedplus/synthetic/images/a.jpg", b"\xff\xd8 user image")
    return root


def _own_dataset(c: Ctx) -> Path:
    from paidvit.synth import generate_dataset  # noqa: F401 (import check only)

    out = c.path("own")
    out.mkdir()
    import subprocess
    import sys

    subprocess.run([sys.executable, "-m", "paidvit", "synth", str(out), "--train", "2", "--val",
                    "1", "--lightbox", "1", "--sunlamp", "1", "--size", "64x40", "--quiet",
                    "--no-sheet"], check=True, capture_output=True)  # fmt: skip
    return out


def data_cases(full) -> Iterator[Case]:
    check = lambda c, root: ["data", "check", str(root)]  # noqa: E731
    yield Case("data check", "path", "root missing", lambda c: ["data", "check", "nope"])
    yield Case(
        "data check", "path", "root is a file", lambda c: ["data", "check", str(c.write("f", "x"))]
    )
    yield Case(
        "data check",
        "value",
        "--splits bogus",
        lambda c: ["data", "check", str(c.data), "--splits", "bogus"],
    )
    for opt, low in (("--workers", "0"), ("--max-problems", "-1")):  # 0 problems: print none
        yield from count_cases("data check", opt,
                               lambda v, o=opt: ["data", "check", "ROOT", o, v],
                               values=(low, "1000000000", "abc", "1_0"))  # fmt: skip
    yield from _root_faults("data check", check, expect_ok=())
    yield from _root_faults("data check", check, kinds=("labels", "image"), labels=TEST_LABELS)

    def show(c, *extra, root=None):
        return ["data", "show", str(root or c.data), "--out", str(c.path("s.png")),
                "--n", "2", *extra]  # fmt: skip

    for v in ("0", "-1", "100000000", "abc"):
        yield Case("data show", "value", f"--n {v}", lambda c, v=v: [*show(c)[:-2], "--n", v])
    yield Case("data show", "value", "--split bogus", lambda c: show(c, "--split", "bogus"))
    yield Case("data show", "value", "--seed -1", lambda c: show(c, "--seed", "-1"))
    yield Case("data show", "value", "--set no.such=1", lambda c: show(c, "--set", "no.such=1"))
    yield Case("data show", "path", "--config missing", lambda c: show(c, "--config", "nope.yaml"))
    yield Case("data show", "path", "--cache missing", lambda c: show(c, "--cache", "nope"))
    yield Case(
        "data show",
        "input file",
        "--cache with malformed meta.json",
        lambda c: show(c, "--cache", str(_broken_cache(c, "meta.json"))),
    )
    yield Case(
        "data show", "output", "--out .gif", lambda c: [*show(c)[:3], "--out", str(c.path("s.gif"))]
    )
    yield from out_cases("data show",
                         lambda c, out: [*show(c)[:3], "--out", out, "--n", "2"],
                         is_dir=False, suffix=".png", tmpfs=full)  # fmt: skip
    yield from _root_faults("data show", lambda c, root: show(c, root=root),
                            kinds=("labels", "camera", "image"))  # fmt: skip

    def cache(c, *extra, root=None, out=None):
        return ["data", "cache", str(root or c.data), "--out", out or str(c.path("cache")),
                "--size", "32", *extra]  # fmt: skip

    for opt in ("--size", "--region", "--workers"):
        yield from count_cases(
            "data cache",
            opt,
            lambda v, o=opt: ["data", "cache", "R", "--out", "C", o, v],
            values=("0", "-1", "1e9", "nan", "inf"),
        )
    yield from out_cases("data cache", lambda c, out: cache(c, out=out), is_dir=True, tmpfs=full)
    yield from _root_faults("data cache", lambda c, root: cache(c, root=root),
                            kinds=("labels", "camera", "image"))  # fmt: skip


def _broken_cache(c: Ctx, name: str) -> Path:
    cache = c.copy(c.world / "cache", "cache")
    (cache / name).write_text('{"version": ')
    return cache


def config_cases() -> Iterator[Case]:
    from paidvit.config import Config
    from paidvit.config_bounds import Choice, Interval, schema_leaves

    for leaf in schema_leaves(Config):
        rng = leaf.range
        values: list[str] = []
        if isinstance(rng, Interval):
            if rng.low > -1e300:
                values.append(
                    str(int(rng.low) - 1) if leaf.base_type is int else repr(rng.low - 0.5)
                )
            if leaf.base_type is float:
                values.append("nan")
        elif isinstance(rng, Choice):
            values.append("[bogus]" if rng.each else "bogus")
        for value in values:
            yield Case("config show", "config value", f"--set {leaf.key}={value}",
                       lambda c, k=leaf.key, v=value: ["config", "show", "--set", f"{k}={v}"],
                       expect_in=leaf.key)  # fmt: skip
    for name, text in YAML_FAULTS:
        yield Case(
            "config show",
            "config file",
            name,
            lambda c, t=text: ["config", "show", str(_yaml(c, t))],
            check=_no_pwned,
        )
    yield Case("config show", "path", "config missing", lambda c: ["config", "show", "nope.yaml"])
    yield Case(
        "config show",
        "path",
        "config is a FIFO",
        lambda c: ["config", "show", str(c.fifo("f.yaml"))],
    )
    yield Case(
        "config show",
        "path",
        "config is a folder",
        lambda c: ["config", "show", str(c.path("d").mkdir() or c.path("d"))],
    )
    yield Case(
        "config show", "value", "--set without =", lambda c: ["config", "show", "--set", "x"]
    )


def _no_pwned(c: Ctx, res) -> str | None:
    return "YAML ran code" if (c.dir / "PWNED").exists() else None


def train_cases(full) -> Iterator[Case]:
    yield from _root_faults("train", lambda c, root: train_args(c, root))
    for name, text in YAML_FAULTS:  # no --set that would override the faulty key
        yield Case("train", "config file", name,
                   lambda c, t=text: ["train", "--config", str(_yaml(c, t)), "--data", str(c.data),
                                      "--out", str(c.path("run")), "--set",
                                      "model.backbone.img_size=32"], check=_no_pwned)  # fmt: skip
    for key, value in (("train.epochs", "-5"), ("train.batch_size", "0"), ("data.pad", "-1"),
                       ("train.ema_decay", "2"), ("model.depth_ref_m", "0"),
                       ("train.base_lr", "inf"), ("train.clip_grad_norm", "nan"),
                       ("eval.domains", "[bogus]"), ("train.max_steps", "0")):  # fmt: skip
        yield Case(
            "train",
            "config value",
            f"--set {key}={value}",
            lambda c, k=key, v=value: [*train_args(c), "--set", f"{k}={v}"],
        )
    yield from out_cases("train", lambda c, out: train_args(c, out=out), is_dir=True, tmpfs=full)
    yield Case("train", "path", "--data missing", lambda c: train_args(c, c.path("nope")))
    yield Case(
        "train", "path", "--config missing", lambda c: [*train_args(c), "--config", "x.yaml"]
    )
    for name, make in _resume_faults():
        yield Case("train", "run folder", name, make, timeout=180)
    yield Case("train", "documented", "resume after a torn last metrics.jsonl line",
               lambda c: ["train", "--resume", str(_torn_run(c)), "--set", "train.epochs=2"],
               expect="ok", timeout=180)  # fmt: skip
    yield Case("train", "signal", "SIGTERM during training, then nothing lost",
               lambda c: train_args(c, None, "--set", "train.epochs=50"),
               expect="stopped", signal_after=(25.0, signal.SIGTERM), check=_has_last,
               timeout=120)  # fmt: skip
    yield Case("train", "signal", "SIGINT during training",
               lambda c: train_args(c, None, "--set", "train.epochs=50"),
               expect="stopped", signal_after=(25.0, signal.SIGINT), check=_has_last,
               timeout=120)  # fmt: skip


def _has_last(c: Ctx, res) -> str | None:
    ok = (c.path("run") / "checkpoints" / "last.pt").exists()
    return None if ok else "no checkpoint after the signal"


def _run_copy(c: Ctx) -> Path:
    return c.copy(c.run, "run")


def _torn_run(c: Ctx) -> Path:
    run = _run_copy(c)
    with open(run / "metrics.jsonl", "a") as f:
        f.write('{"event": "train", "st')
    return run


def _resume_faults():
    def edit(fn):
        def make(c: Ctx) -> list[str]:
            run = _run_copy(c)
            fn(run)
            return ["train", "--resume", str(run), "--set", "train.epochs=2"]

        return make

    yield "--resume of a missing folder", lambda c: ["train", "--resume", str(c.path("nope"))]
    yield "--resume without last.pt", edit(lambda r: (r / "checkpoints" / "last.pt").unlink())
    yield (
        "--resume with a truncated last.pt",
        edit(lambda r: (r / "checkpoints" / "last.pt").write_bytes(b"PK\x03\x04")),
    )
    yield (
        "--resume with malformed config.yaml",
        edit(lambda r: (r / "config.yaml").write_text("model: [\n")),
    )
    yield (
        "--resume with --set changing the model",
        lambda c: ["train", "--resume", str(_run_copy(c)), "--set", "model.backbone.depth=3"],
    )
    yield "--resume while another process holds the run", _locked_run
    yield "--out into a run another process holds", lambda c: train_args(c, out=_locked_run(c)[2])


def _locked_run(c: Ctx) -> list[str]:
    """A run folder whose lock a live sleeping process holds (started here)."""
    import subprocess
    import sys
    import time

    run = _run_copy(c)
    code = ("import sys, time; from paidvit.files.lock import FolderLock; "
            "lock = FolderLock(sys.argv[1], 'run folder').acquire(); print('locked', flush=True); "
            "time.sleep(120)")  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-c", code, str(run)], stdout=subprocess.PIPE)
    proc.stdout.readline()
    (c.dir / "holder.pid").write_text(str(proc.pid))
    time.sleep(0.1)
    return ["train", "--resume", str(run), "--set", "train.epochs=2"]


def all_cases(full) -> list[Case]:
    from sweep.catalogue_models import (
        ablate_cases,
        adapt_cases,
        demo_cases,
        eval_cases,
        export_cases,
        predict_cases,
        report_cases,
        score_cases,
        submit_cases,
    )  # fmt: skip

    cases: list[Case] = []
    for builder in (
        lambda: synth_cases(full),
        lambda: data_cases(full),
        config_cases,
        lambda: train_cases(full),
        lambda: eval_cases(full),
        lambda: submit_cases(full),
        lambda: score_cases(full),
        lambda: report_cases(full),
        lambda: predict_cases(full),
        lambda: export_cases(full),
        lambda: ablate_cases(full),
        lambda: adapt_cases(full),
        demo_cases,
    ):
        cases.extend(builder())
    return cases


__all__ = ["all_cases", "json"]
