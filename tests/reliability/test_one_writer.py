"""Every write and every delete in the package goes through ``paidvit.files``.

A static check over ``src/paidvit``: a raw ``write_text``, ``open(..., "w")``,
``torch.save``, ``savefig``, ``cv2.imwrite``, ``np.save``, ``rmtree`` or ``unlink``
outside ``paidvit/files/`` fails this test unless it is one of the reviewed exceptions
below, each with its reason. New code uses ``write_*``/``atomic_output`` (atomic, one-line
errors) and deletes only through :class:`paidvit.files.Manifest`.
"""

from __future__ import annotations

import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "src" / "paidvit"
RAW_CALLS = re.compile(
    r"\.write_text\(|\.write_bytes\(|open\([^)]*[\"'][wax]b?\+?[\"']|json\.dump\(|torch\.save\(|"
    r"\.savefig\(|cv2\.imwrite\(|np\.save\(|\.to_csv\(|shutil\.(rmtree|move)\(|os\.remove\(|"
    r"\.unlink\(|os\.unlink\(|\.rmdir\(|os\.replace\(|\.rename\("
)
REVIEWED = {
    ("train/run_dir.py", 'open(run.metrics, "a"'): "metrics.jsonl is an append-only log "
    "(torn lines tolerated by every reader, dropped on resume)",
    ("train/run_dir.py", "os.replace(run.run_json, kept)"): "keeps an unreadable run.json "
    "aside instead of overwriting it",
    ("train/checkpoint.py", "torch.save(obj, f)"): "f is atomic_output's guarded file",
    ("eval/figures.py", 'fig.savefig(f, format="png"'): "f is atomic_output's guarded file",
    ("data/cache.py", '(out / "meta.json").unlink('): "the cache's own meta.json (recorded "
    "in its manifest), removed so that a rebuild cut short is no cache",
    ("demo/dataset.py", "(root / STAMP_NAME).unlink("): "the demo's own stamp (recorded in "
    "the dataset's manifest), removed before regenerating",
}


def _code(line: str) -> str:
    return line.split("#", 1)[0]


def test_no_raw_writes_or_deletes_outside_paidvit_files():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE).as_posix()
        if relative.startswith("files/"):
            continue
        in_docstring = False
        for number, line in enumerate(path.read_text().splitlines(), start=1):
            if line.count('"""') == 1:
                in_docstring = not in_docstring
                continue
            code = _code(line)
            if in_docstring or not RAW_CALLS.search(code):
                continue
            if not any(rel == relative and text in code for rel, text in REVIEWED):
                found.append(f"{relative}:{number}: {line.strip()}")
    assert found == [], "write through paidvit.files (or review and list it here):\n" + "\n".join(
        found
    )


def test_every_reviewed_exception_still_exists():
    """The allow-list shrinks with the code: a stale entry fails."""
    for relative, text in REVIEWED:
        assert text in (PACKAGE / relative).read_text(), (relative, text)
