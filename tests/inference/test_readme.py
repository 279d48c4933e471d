"""The README's Python example runs as written (with a tiny checkpoint and the mini dataset)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import cv2
import numpy as np

README = Path(__file__).resolve().parents[2] / "README.md"


def _example() -> str:
    text = README.read_text()
    section = text[text.index("## Inference and export") :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_example_runs(tiny_ckpt, speedplus_mini, tmp_path, monkeypatch, capsys):
    code = _example()
    assert len(code.strip().splitlines()) <= 10
    (tmp_path / "runs/tiny/checkpoints").mkdir(parents=True)
    shutil.copy(tiny_ckpt, tmp_path / "runs/tiny/checkpoints/best.pt")
    (tmp_path / "speedplus-mini").symlink_to(speedplus_mini)
    cv2.imwrite(str(tmp_path / "frame.png"), np.zeros((1200, 1920), np.uint8))
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(README), "exec"), {})
    printed = capsys.readouterr().out
    assert "q_wxyz" in printed and "σ(t) [m]" in printed and "pass2" in printed
