"""Every numeric option of every command has a declared range (a parser walk).

A bare ``type=int`` or ``type=float`` accepts ``nan``, ``inf``, negative counts and
``1e308``; the options of :mod:`paidvit.cli_args` do not. This test walks the whole
parser, so an option added later without a range fails here.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

import pytest

from paidvit.cli import build_parser, main
from paidvit.config_bounds import Interval

REVIEWED_BARE = {
    ("export", "--opset"): "its range depends on --exporter; check_export_target refuses "
    "it in one line before anything is written",
}
"""(command, option) → why a bare numeric type is accepted there."""

DOCS = Path(__file__).resolve().parents[2] / "docs" / "reliability.md"


def _walk(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _walk(sub, (*prefix, name))
        elif action.option_strings or action.dest:
            yield " ".join(prefix), action


def _numeric_options():
    return [(cmd, a) for cmd, a in _walk(build_parser()) if a.type is not None]


def test_the_walk_sees_every_command():
    commands = {cmd for cmd, _ in _walk(build_parser())}
    for expected in ("train", "evaluate", "submit", "predict", "export", "data cache"):
        assert expected in commands


def test_no_numeric_option_is_a_bare_int_or_float():
    bare = [
        (cmd, a.option_strings[0] if a.option_strings else a.dest)
        for cmd, a in _numeric_options()
        if a.type in (int, float)
    ]
    assert bare, "the walk found no reviewed exception: the test would pass vacuously"
    assert set(bare) == set(REVIEWED_BARE), f"bare numeric options: {sorted(bare)}"


def test_every_real_valued_option_names_an_interval_that_exists_and_is_documented():
    docs = DOCS.read_text(encoding="utf-8")
    named = [(cmd, a) for cmd, a in _numeric_options() if hasattr(a.type, "interval_name")]
    assert len(named) >= 3
    for cmd, action in named:
        module, name = action.type.interval_name.split(":")
        assert isinstance(getattr(importlib.import_module(module), name), Interval)
        assert f"`{cmd} {action.option_strings[0]}`" in docs, (cmd, action.option_strings)


@pytest.mark.parametrize(
    "argv",
    [
        ["data", "cache", "ROOT", "--out", "X", "--region", "nan"],
        ["data", "cache", "ROOT", "--out", "X", "--region", "0.5"],
        ["predict", "img.png", "--checkpoint", "C", "--out", "X", "--mask-threshold", "-1"],
        ["predict", "img.png", "--checkpoint", "C", "--out", "X", "--mask-threshold", "inf"],
        ["export", "--checkpoint", "C", "--out", "m.onnx", "--tolerance", "nan"],
        ["export", "--checkpoint", "C", "--out", "m.onnx", "--tolerance", "0"],
        ["export", "--checkpoint", "C", "--out", "m.onnx", "--tolerance", "1_0"],
        ["data", "check", "ROOT", "--workers", "1_0"],
        ["data", "show", "ROOT", "--out", "s.png", "--n", "١٢"],
    ],
)
def test_an_out_of_range_number_is_one_argparse_line_before_anything_runs(argv, capsys, tmp_path,
                                                                          monkeypatch):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("paidvit") and argv[-2] in err[-1], err
    assert "Traceback" not in "\n".join(err)
    assert list(tmp_path.iterdir()) == []


def test_a_nan_parity_tolerance_is_refused_by_the_api_too():
    from paidvit.errors import UserError
    from paidvit.export.parity import check_parity

    with pytest.raises(UserError, match="parity tolerance must be a finite number > 0"):
        check_parity("missing.onnx", None, tolerance=float("nan"))
