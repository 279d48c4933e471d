"""The cases of the commands that read a model or its outputs: evaluate, submit, score,
report, predict, export, ablate, adapt, demo and lab (see :mod:`sweep.catalogue`)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

from sweep.cases import (
    TEST_LABELS,
    ckpt_cases,
    count_cases,
    faulty_root,
    out_cases,
)  # fmt: skip
from sweep.catalogue import _root_faults, _yaml
from sweep.faults import CAMERA_FAULTS, IMAGE_FAULTS
from sweep.runner import Case, Ctx
from sweep.world import TINY, fast_sets


def eval_cases(full) -> Iterator[Case]:
    def ev(c, *extra, ckpt=None, root=None, out=None):
        return ["evaluate", "--checkpoint", str(ckpt or c.run), "--data", str(root or c.data),
                "--out", out or str(c.path("eval")), "--no-progress", "--no-report",
                "--domains", "lightbox", *extra]  # fmt: skip

    yield from ckpt_cases("evaluate", lambda c, ck: ev(c, ckpt=ck))
    yield from out_cases(
        "evaluate", lambda c, out: ev(c, out=out), is_dir=True, tmpfs=full, shared_dir=True
    )
    yield from _root_faults("evaluate", lambda c, root: ev(c, root=root),
                            kinds=("labels", "camera", "image"), labels=TEST_LABELS)  # fmt: skip
    for opt, low in (("--batch-size", "0"), ("--workers", "-1")):  # 0 workers: load in-process
        yield from count_cases("evaluate", opt, lambda v, o=opt: ["evaluate", "--checkpoint",
                               "C", "--data", "D", "--out", "O", o, v],
                               values=(low, "1000000000", "abc", "1_0"))  # fmt: skip
    yield Case("evaluate", "value", "--domains bogus", lambda c: [*ev(c), "--domains", "bogus"])
    yield Case(
        "evaluate", "value", "--device cuda (no GPU)", lambda c: [*ev(c), "--device", "cuda"]
    )
    yield Case("evaluate", "value", "--device bogus", lambda c: [*ev(c), "--device", "tpu9"])
    yield Case(
        "evaluate",
        "value",
        "--boxes file without --boxes-file",
        lambda c: [*ev(c), "--boxes", "file"],
    )
    for name, text in _boxes_faults():
        yield Case("evaluate", "csv", f"--boxes-file: {name}",
                   lambda c, t=text: [*ev(c), "--boxes", "file", "--boxes-file",
                                      str(c.write("boxes.csv", t))])  # fmt: skip


def _boxes_faults():
    good = "lightbox,img000001.jpg,10,10,200,150\n"
    return [("empty", ""), ("not CSV", "{json: 1}\n"),
            ("NaN box", "lightbox,img000001.jpg,nan,1,2,3\n"),
            ("x1 > x2", "lightbox,img000001.jpg,200,10,10,150\n"),
            ("outside the image", "lightbox,img000001.jpg,5000,5000,6000,6000\n"),
            ("unknown image", "lightbox,nope.jpg,10,10,200,150\n"),
            ("duplicate row", good * 2), ("5 columns", "lightbox,img000001.jpg,1,2,3\n"),
            ("1_0 as a number", "lightbox,img000001.jpg,1_0,10,200,150\n")]  # fmt: skip


def _submission_rows(c: Ctx) -> tuple[list[str], list[str]]:
    rows = (c.world / "sub.csv").read_text().splitlines()
    return rows, rows[0].split(",")


def _first_row(rows: list[str], first: list[str], *values: str) -> str:
    return "\n".join([",".join(first[:2] + list(values)), *rows[1:]]) + "\n"


SUBMISSION_FAULTS = [
    ("empty file", lambda rows, first: ""),
    ("a header row", lambda rows, first: "domain,filename,qw,qx,qy,qz,tx,ty,tz\n"
     + "\n".join(rows) + "\n"),
    ("NaN quaternion", lambda r, f: _first_row(r, f, "nan", "0", "0", "0", "0", "0", "5")),
    ("quaternion 1e-300", lambda r, f: _first_row(r, f, "1e-300", "0", "0", "0", "0", "0", "5")),
    ("quaternion 1e300,1e300", lambda r, f: _first_row(r, f, "1e300", "1e300", "0", "0", "0",
                                                         "0", "5")),
    ("zero quaternion", lambda r, f: _first_row(r, f, "0", "0", "0", "0", "0", "0", "5")),
    ("1_0 as a number", lambda r, f: _first_row(r, f, "1_0", "0", "0", "0", "0", "0", "5")),
    ("Arabic-Indic digits", lambda r, f: _first_row(r, f, "١", "0", "0", "0", "0", "0", "5")),
    ("infinite position", lambda r, f: _first_row(r, f, "1", "0", "0", "0", "0", "0", "inf")),
    ("a missing row", lambda rows, first: "\n".join(rows[1:]) + "\n"),
    ("a duplicate row", lambda rows, first: "\n".join([rows[0], *rows]) + "\n"),
    ("an unknown image", lambda rows, first: "\n".join(
        [rows[0].replace(first[1], "nope.jpg"), *rows[1:]]) + "\n"),
    ("an extra column", lambda rows, first: "\n".join([rows[0] + ",1", *rows[1:]]) + "\n"),
    ("too few columns", lambda rows, first: "\n".join([",".join(first[:6]), *rows[1:]]) + "\n"),
    ("an unknown domain", lambda rows, first: "\n".join(
        [rows[0].replace(first[0], "moon", 1), *rows[1:]]) + "\n"),
    ("binary garbage", lambda rows, first: "\x00\x01\x02" * 100),
]  # fmt: skip
"""Faults of a Kelvins submission (made from the world's own good one)."""


STABLY_NORMALISED = ("quaternion 1e-300", "quaternion 1e300,1e300")
"""Quaternions scored after the stable normalisation docs/reliability.md documents."""


def score_cases(full) -> Iterator[Case]:
    def score(c, sub, *extra, root=None):
        return ["score", "--submission", str(sub), "--data", str(root or c.data), *extra]

    for name, make in SUBMISSION_FAULTS:
        documented = name in STABLY_NORMALISED
        yield Case("score", "documented" if documented else "csv", f"submission: {name}",
                   lambda c, m=make: score(c, c.write("sub.csv", m(*_submission_rows(c)))),
                   expect="ok" if documented else "refuse")  # fmt: skip
    yield Case("score", "path", "submission missing", lambda c: score(c, c.path("nope.csv")))
    yield Case("score", "path", "submission is a FIFO", lambda c: score(c, c.fifo("s.csv")))
    yield Case(
        "score",
        "documented",
        "the project's own submission",
        expect="ok",
        make=lambda c: score(c, c.world / "sub.csv"),
    )
    yield from _root_faults("score", lambda c, root: score(c, c.world / "sub.csv", root=root),
                            kinds=("labels",), labels=TEST_LABELS)  # fmt: skip
    yield from out_cases("score", lambda c, out: score(c, c.world / "sub.csv", "--out", out),
                         is_dir=True, tmpfs=full, shared_dir=True)  # fmt: skip


def submit_cases(full) -> Iterator[Case]:
    def sub(c, *extra, ckpt=None, root=None, out=None):
        return ["submit", "--checkpoint", str(ckpt or c.run), "--data", str(root or c.data),
                "--out", out or str(c.path("sub.csv")), "--no-progress", *extra]  # fmt: skip

    yield from ckpt_cases("submit", lambda c, ck: sub(c, ckpt=ck))
    yield Case("submit", "output", "--out over a good submission on a full disk",
               lambda c: sub(c, out=str(_good_sub_on_full_disk(c, full))),
               protect=lambda c: [full.folder(c) / "sub.csv"], timeout=180)  # fmt: skip
    yield from out_cases("submit", lambda c, out: sub(c, out=out), is_dir=False, suffix=".csv")
    yield from _root_faults("submit", lambda c, root: sub(c, root=root),
                            kinds=("camera", "image"), labels=TEST_LABELS)  # fmt: skip
    yield Case(
        "submit",
        "documented",
        "test label files deleted (submit must not need them)",
        lambda c: sub(c, root=_no_test_labels(c)),
        expect="ok",
    )
    yield Case("submit", "path", "--predictions missing", lambda c: ["submit", "--predictions",
               str(c.path("nope.csv")), "--out", str(c.path("s.csv"))])  # fmt: skip
    yield Case(
        "submit",
        "csv",
        "--predictions with a NaN row",
        lambda c: [
            "submit",
            "--predictions",
            str(_nan_predictions(c)),
            "--out",
            str(c.path("s.csv")),
        ],
    )
    yield Case(
        "submit",
        "csv",
        "--predictions torn",
        lambda c: [
            "submit",
            "--predictions",
            str(c.write("p.csv", (c.world / "eval" / "predictions.csv").read_text()[:700])),
            "--out",
            str(c.path("s.csv")),
        ],
    )


def _no_test_labels(c: Ctx) -> Path:
    root = c.copy(c.data, "data")
    for domain in ("lightbox", "sunlamp"):
        (root / domain / "test.json").unlink()
    return root


def _nan_predictions(c: Ctx) -> Path:
    lines = (c.world / "eval" / "predictions.csv").read_text().splitlines()
    cells = lines[1].split(",")
    cells[4] = "nan"
    return c.write("p.csv", "\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")


def _good_sub_on_full_disk(c: Ctx, full) -> Path:
    """An earlier good submission on a disk that is then filled up."""
    folder = full(c, keep=[c.world / "sub.csv"])
    return folder / "sub.csv"


def report_cases(full) -> Iterator[Case]:
    def rep(c, ev, *extra):
        return ["report", "--eval", str(ev), "--out", str(c.path("report")), "--no-gradcam",
                "--no-progress", *extra]  # fmt: skip

    yield Case("report", "path", "--eval missing", lambda c: rep(c, c.path("nope")))
    yield Case(
        "report",
        "path",
        "--eval an empty folder",
        lambda c: rep(c, c.path("e").mkdir() or c.path("e")),
    )
    for name, target, text in (("metrics.json malformed", "metrics.json", '{"sources": '),
                               ("metrics.json empty", "metrics.json", ""),
                               ("predictions.csv torn", "predictions.csv", None),
                               ("predictions.csv NaN cell", "predictions.csv", "nan"),
                               ("metrics.json with NaN", "metrics.json", "NaN")):  # fmt: skip
        yield Case(
            "report",
            "input file",
            name,
            lambda c, t=target, x=text: rep(c, _broken_eval(c, t, x)),
            timeout=120,
        )
    yield from out_cases("report", lambda c, out: [*rep(c, c.world / "eval")[:3], "--out", out,
                         "--no-gradcam", "--no-progress"], is_dir=True, tmpfs=full,
                         shared_dir=True)  # fmt: skip


def _broken_eval(c: Ctx, target: str, text: str | None) -> Path:
    ev = c.copy(c.world / "eval", "eval")
    path = ev / target
    if text is None:
        path.write_text(path.read_text()[:600])
    elif text == "nan" and target == "predictions.csv":
        lines = path.read_text().splitlines()
        cells = lines[1].split(",")
        cells[4] = "nan"
        path.write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")
    elif text == "NaN":  # the first number of the first table row
        data = json.loads(path.read_text())
        row = next(iter(next(iter(data["domains"].values())).values()))
        row["E_R_deg"]["median"] = float("nan")
        path.write_text(json.dumps(data, allow_nan=True))
    else:
        path.write_text(text)
    return ev


def predict_cases(full) -> Iterator[Case]:
    def image(c) -> Path:
        return sorted((c.data / "lightbox" / "images").iterdir())[0]

    def pr(c, img=None, *extra, ckpt=None, out=None):
        return ["predict", str(img or image(c)), "--checkpoint", str(ckpt or c.run),
                "--camera", str(c.data / "camera.json"), "--out", out or str(c.path("pred")),
                *extra]  # fmt: skip

    yield from ckpt_cases("predict", lambda c, ck: pr(c, ckpt=ck))
    yield from out_cases(
        "predict", lambda c, out: pr(c, out=out), is_dir=True, tmpfs=full, shared_dir=True
    )
    for name, mutate in IMAGE_FAULTS:
        yield Case(
            "predict", "input file", name, lambda c, m=mutate: pr(c, _faulty_image(c, image(c), m))
        )
    yield Case(
        "predict", "input file", "float TIFF with values 0..1000", lambda c: pr(c, _float_tiff(c))
    )
    yield Case("predict", "path", "image missing", lambda c: pr(c, c.path("nope.jpg")))
    yield Case(
        "predict",
        "input file",
        "unsupported extension .gif",
        lambda c: pr(c, c.write("x.gif", b"GIF89a")),
    )
    for name, mutate in CAMERA_FAULTS:
        yield Case("predict", "input file", name,
                   lambda c, m=mutate: [*pr(c)[:4], "--camera", str(_faulty_camera(c, m)),
                                        "--out", str(c.path("pred"))])  # fmt: skip
    for box in ("nan,1,2,3", "200,10,10,150", "5000,5000,6000,6000", "1,2,3", "a,b,c,d",
                "1_0,1,200,150"):  # fmt: skip
        yield Case("predict", "value", f"--bbox {box}", lambda c, b=box: pr(c, None, "--bbox", b))
    for t in ("-1", "0", "1", "nan", "2"):
        yield Case(
            "predict",
            "value",
            f"--mask-threshold {t}",
            lambda c, t=t: pr(c, None, "--mask-threshold", t),
        )
    yield Case(
        "predict",
        "documented",
        "a filename with $x$ and spaces",
        lambda c: pr(c, c.copy(image(c), "im $x^2$ é.jpg")),
        expect="ok",
    )


def _faulty_image(c: Ctx, source: Path, mutate) -> Path:
    path = c.copy(source, "in/" + source.name)
    mutate(path)
    return path


def _faulty_camera(c: Ctx, mutate) -> Path:
    path = c.copy(c.data / "camera.json", "camera.json")
    mutate(path)
    return path


def _float_tiff(c: Ctx) -> Path:
    import numpy as np
    from PIL import Image

    path = c.path("f.tif")
    Image.fromarray((np.random.default_rng(0).random((200, 320)) * 1000).astype("float32")).save(
        path
    )
    return path


def export_cases(full) -> Iterator[Case]:
    def ex(c, *extra, ckpt=None, out=None):
        return ["export", "--checkpoint", str(ckpt or c.run), "--out",
                out or str(c.path("m.onnx")), *extra]  # fmt: skip

    yield from ckpt_cases("export", lambda c, ck: ex(c, ckpt=ck))
    yield from out_cases("export", lambda c, out: ex(c, out=out), is_dir=False, suffix=".onnx",
                         tmpfs=full)  # fmt: skip
    for v in ("999", "16", "-1", "abc"):
        yield Case("export", "value", f"--opset {v}", lambda c, v=v: ex(c, "--opset", v))
    for v in ("nan", "0", "-1", "inf"):
        yield Case("export", "value", f"--tolerance {v}", lambda c, v=v: ex(c, "--tolerance", v))
    yield Case("export", "value", "--out with .txt", lambda c: ex(c, out=str(c.path("m.txt"))))


def ablate_cases(full) -> Iterator[Case]:
    def ab(c, *extra):  # the world's run is the tiny config with the fast settings
        return ["ablate", "--data", str(c.data), "--out", str(c.path("ab")), "--no-progress",
                "--domains", "lightbox", *fast_sets(), *extra]  # fmt: skip

    yield Case("ablate", "documented", "the world's run, evaluated (no training)",
               lambda c: ab(c, "--configs", str(TINY), "--runs", str(c.run)), expect="ok",
               timeout=180)  # fmt: skip

    yield Case("ablate", "path", "--configs missing", lambda c: ab(c, "--configs", "nope.yaml"))
    yield Case(
        "ablate",
        "config file",
        "--configs malformed",
        lambda c: ab(c, "--configs", str(_yaml(c, "model: [\n"))),
    )
    yield Case(
        "ablate",
        "value",
        "--runs count differs from --configs",
        lambda c: ab(c, "--configs", str(TINY), str(TINY), "--runs", str(c.run)),
    )
    yield Case(
        "ablate",
        "path",
        "--runs missing folder",
        lambda c: ab(c, "--configs", str(TINY), "--runs", str(c.path("nope"))),
    )
    yield Case("ablate", "value", "--domains bogus",
               lambda c: [*ab(c, "--configs", str(TINY), "--runs", str(c.run)),
                          "--domains", "bogus"], expect_in="bogus")  # fmt: skip
    yield Case(
        "ablate",
        "value",
        "--boxes file without --boxes-file",
        lambda c: ab(c, "--configs", str(TINY), "--runs", str(c.run), "--boxes", "file"),
        expect_in="--boxes-file",
    )
    yield Case("ablate", "output", "--out is a file",
               lambda c: ["ablate", "--data", str(c.data), "--out", str(c.write("f", "x")),
                          "--configs", str(TINY), "--runs", str(c.run)],
               protect=lambda c: [c.path("f")])  # fmt: skip
    for opt, low in (("--batch-size", "0"), ("--workers", "-1")):
        yield from count_cases(
            "ablate",
            opt,
            lambda v, o=opt: ["ablate", "--configs", "x", "--data", "d", "--out", "o", o, v],
            values=(low, "abc", "1_0"),
        )


def adapt_cases(full) -> Iterator[Case]:
    def ad(c, *extra, ckpt=None, root=None, out=None):
        return ["adapt", "--checkpoint", str(ckpt or c.run), "--data", str(root or c.data),
                "--domain", "lightbox", "--out", out or str(c.path("adapted")), "--steps", "2",
                "--images", "4", "--no-progress", *extra]  # fmt: skip

    yield from ckpt_cases("adapt", lambda c, ck: ad(c, ckpt=ck))
    yield from out_cases("adapt", lambda c, out: ad(c, out=out), is_dir=True, tmpfs=full)
    yield Case(
        "adapt",
        "documented",
        "the domain's label file deleted (adapt never reads it)",
        lambda c: ad(c, root=_no_test_labels(c)),
        expect="ok",
        timeout=180,
    )
    yield Case(
        "adapt",
        "input file",
        "a domain with no images",
        lambda c: ad(c, root=_no_images(c)),
        expect_in="lightbox",
    )
    for name, mutate in CAMERA_FAULTS[:6]:
        yield Case("adapt", "input file", name,
                   lambda c, m=mutate: ad(c, root=faulty_root(c, "camera", m, TEST_LABELS)),
                   expect_in="camera.json")  # fmt: skip
    for opt, values in (("--images", ("0", "-1", "1000000000000", "abc")),
                        ("--steps", ("0", "-1", "1000000000000", "1_0"))):  # fmt: skip
        for value in values:
            yield Case("adapt", "value", f"{opt} {value!r}",
                       lambda c, o=opt, v=value: [*ad(c)[:-5], o, v, "--no-progress"],
                       expect_in=opt)  # fmt: skip
    yield Case("adapt", "value", "--domain bogus", lambda c: [*ad(c), "--domain", "moon"])
    for name, text in _boxes_faults()[:5]:
        yield Case(
            "adapt",
            "csv",
            f"--boxes-file: {name}",
            lambda c, t=text: [*ad(c), "--boxes-file", str(c.write("boxes.csv", t))],
        )


def _no_images(c: Ctx) -> Path:
    root = c.copy(c.data, "data")
    for image in (root / "lightbox" / "images").iterdir():
        image.unlink()
    return root


def demo_cases() -> Iterator[Case]:
    for command in ("demo", "lab"):
        yield Case(command, "data loss", "--out a non-empty folder of the user's",
                   lambda c, cmd=command: [cmd, "--smoke", "--no-progress", "--out",
                                           str(c.write("out/notes.txt", "keep\n").parent)],
                   protect=lambda c: [c.path("out/notes.txt")])  # fmt: skip
        yield Case(command, "data loss", "--out/run holding user files and no checkpoint",
                   lambda c, cmd=command: [cmd, "--smoke", "--no-progress", "--out",
                                           str(c.write("out/run/mine.txt", "keep\n").parents[1])],
                   protect=lambda c: [c.path("out/run/mine.txt")])  # fmt: skip
        yield Case(command, "output", "--out is a file",
                   lambda c, cmd=command: [cmd, "--smoke", "--out", str(c.write("f", "x"))],
                   protect=lambda c: [c.path("f")])  # fmt: skip
        for opt, v in (("--steps", "0"), ("--steps", "-1"), ("--workers", "0"),
                       ("--steps", "1000000000000")):  # fmt: skip
            yield Case(command, "value", f"{opt} {v}",
                       lambda c, cmd=command, o=opt, v=v: [cmd, "--smoke", o, v, "--out",
                                                           str(c.path("o"))])  # fmt: skip
    for v in ("abc", "-5m", "0", "1000000h", "nanm"):
        yield Case(
            "lab",
            "value",
            f"--budget {v}",
            lambda c, v=v: ["lab", "--smoke", "--budget", v, "--out", str(c.path("o"))],
        )
