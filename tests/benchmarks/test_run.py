"""The benchmark entry point end to end on its tiny setting, and its docs section."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

from tests.benchmarks.conftest import BENCH_DIR

OTHER_SECTION = (
    "## Model\n\n<!-- bench:model-tiny:start -->\nanother engineer's table\n"
    "<!-- bench:model-tiny:end -->\n"
)


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(BENCH_DIR / "run.py"), *args],
        cwd=cwd, capture_output=True, text=True, timeout=900,
    )  # fmt: skip


def test_tiny_setting_end_to_end(tmp_path: Path, speedplus_mini: Path) -> None:
    """All five sections, one timed round each (the test checks the plumbing, not the
    numbers); the loader reads the session's small synthetic set (320×200)."""
    doc = tmp_path / "benchmarks.md"
    doc.write_text("# Benchmarks\n\nintro\n\n" + OTHER_SECTION)
    out = tmp_path / "results"
    proc = _run("--setting", "tiny", "--warmup", "0", "--repeats", "1", "--out", str(out),
                "--data", str(speedplus_mini), "--update-docs", "--doc", str(doc),
                cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (path,) = out.glob("tiny-*.json")
    result = json.loads(path.read_text())
    sections = result["sections"]
    assert list(sections) == ["a", "b", "c", "d", "e"]
    for letter, section in sections.items():
        assert section["status"] == "ok", (letter, section.get("error"))
        assert section["figures"], letter
        for figure in section["figures"]:
            assert math.isfinite(figure["ratio"]) and figure["ratio"] > 0, (letter, figure)
    machine = result["machine"]
    assert machine["torch_threads"] >= 1
    assert machine["omp_wait_policy"] == os.environ.get("OMP_WAIT_POLICY", "PASSIVE")
    assert machine["load_average_end"] is not None
    text = doc.read_text()
    assert text.startswith("# Benchmarks\n\nintro\n\n<!-- bench:summary:start -->\n## Summary")
    assert text.endswith("<!-- bench:summary:end -->\n\n" + OTHER_SECTION)
    for letter in sections:
        assert f"| ({letter}) |" in text
    assert f"{machine['torch_threads']} threads" in text


def test_unknown_section_is_refused(tmp_path: Path) -> None:
    proc = _run("--only", "a,z", "--out", str(tmp_path), cwd=tmp_path)
    assert proc.returncode != 0 and "unknown section" in proc.stderr
    assert not list(tmp_path.iterdir())
