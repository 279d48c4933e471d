"""The docs and code cite only what a clone has: links, paths and convention sections."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOC_FILES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
SOURCE_FILES = [
    *sorted((REPO / "src").rglob("*.py")),
    *sorted((REPO / "benchmarks").rglob("*.py")),
    *sorted((REPO / "configs").glob("*.yaml")),
    REPO / "Makefile",
]
MD_LINK = re.compile(r"\]\(([^)\s]+)\)")
REPO_PATH = re.compile(
    r"(?<![\w/.-])((?:docs|configs|benchmarks|src|tests)/[\w./-]+\.(?:md|yaml|py|sbatch|png|jpg))"
)
SECTION_REF = re.compile(r"conventions(?:\.md)?`? §(\d+)((?:\s*(?:,|–|-|and)\s*§\d+)*)")


def _sections() -> set[int]:
    text = (REPO / "docs" / "conventions.md").read_text()
    return {int(n) for n in re.findall(r"^## §(\d+) ", text, flags=re.M)}


def test_no_reference_to_the_team_spec() -> None:
    offenders = []
    for path in DOC_FILES + SOURCE_FILES:
        for lineno, line in enumerate(path.read_text().splitlines(), 1):
            if "SPEC.md" in line or re.search(r"\bSPEC §", line):
                offenders.append(f"{path.relative_to(REPO)}:{lineno}")
    assert not offenders, f"references to a file a clone lacks: {offenders}"


def test_relative_links_resolve() -> None:
    missing = []
    for path in DOC_FILES:
        for target in MD_LINK.findall(path.read_text()):
            if re.match(r"^[a-z]+:", target) or target.startswith("#"):
                continue
            file_part = target.split("#", 1)[0]
            if not (path.parent / file_part).exists():
                missing.append(f"{path.relative_to(REPO)} → {target}")
    assert not missing, missing


def test_repository_paths_exist() -> None:
    missing = []
    for path in DOC_FILES + SOURCE_FILES:
        for ref in REPO_PATH.findall(path.read_text()):
            ref = ref.rstrip(".")
            if not (REPO / ref).exists():
                missing.append(f"{path.relative_to(REPO)} → {ref}")
    assert not missing, missing


def test_convention_sections_exist() -> None:
    sections = _sections()
    assert sections == set(range(1, 10))
    bad = []
    for path in DOC_FILES + SOURCE_FILES + sorted((REPO / "tests").rglob("*.py")):
        for first, rest in SECTION_REF.findall(path.read_text()):
            for n in [first, *re.findall(r"§(\d+)", rest)]:
                if int(n) not in sections:
                    bad.append(f"{path.relative_to(REPO)}: §{n}")
    assert not bad, bad
