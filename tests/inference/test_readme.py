"""The README's Python example runs as written (with a tiny checkpoint and the mini dataset)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def _example() -> str:
    text = README.read_text()
    section = text[text.index("## Inference and export") :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_example_runs(tiny_ckpt, tmp_path, monkeypatch, capsys):
    """On a stand-in for what ``make demo`` writes: a tiny checkpoint and one generated
    640×400 lightbox image (the demo's size, so that the example's box is inside it)."""
    from paidvit.synth import generate_dataset

    code = _example()
    assert len(code.strip().splitlines()) <= 10
    demo = tmp_path / "runs" / "demo"
    (demo / "run" / "checkpoints").mkdir(parents=True)
    shutil.copy(tiny_ckpt, demo / "run" / "checkpoints" / "best.pt")
    generate_dataset(demo / "data", n_train=0, n_val=0, n_lightbox=1, n_sunlamp=0,
                     size=(640, 400), progress=False)  # fmt: skip
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(README), "exec"), {})
    printed = capsys.readouterr().out
    assert "q_wxyz" in printed and "σ(t) [m]" in printed and "pass2" in printed
