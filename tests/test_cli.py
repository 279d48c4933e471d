"""The CLI: help everywhere, one-line errors with a non-zero exit."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from paidvit.cli import build_parser, main

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"


def _subcommands(parser):
    for action in parser._actions:
        if action.__class__.__name__ == "_SubParsersAction":
            yield from action.choices.items()


def test_help_on_every_subcommand(capsys):
    parser = build_parser()
    stack = [([], parser)]
    seen = 0
    while stack:
        prefix, p = stack.pop()
        with pytest.raises(SystemExit) as info:
            main([*prefix, "--help"])
        assert info.value.code == 0
        seen += 1
        stack.extend(([*prefix, name], sub) for name, sub in _subcommands(p))
    assert seen >= 3
    assert "usage" in capsys.readouterr().out


def test_config_show_prints_resolved_tree(capsys):
    assert main(["config", "show", str(CONFIG_DIR / "g3.yaml"), "--set", "train.epochs=7"]) == 0
    out = capsys.readouterr().out
    assert "epochs: 7" in out and "token_source: T0-s" in out


def test_user_error_is_one_line_and_exit_2():
    proc = subprocess.run(
        [sys.executable, "-m", "paidvit", "config", "show", "--set", "train.nope=1"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "train.nope" in proc.stderr and "Traceback" not in proc.stderr
