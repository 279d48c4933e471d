"""Import the benchmark scripts (``benchmarks/*.py``, not a package) as their entry point does."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from types import ModuleType

import pytest

BENCH_DIR = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.fixture
def bench(monkeypatch: pytest.MonkeyPatch):
    """``bench("common")`` imports ``benchmarks/common.py`` with the scripts' ``sys.path``."""
    monkeypatch.syspath_prepend(str(BENCH_DIR))

    def load(name: str) -> ModuleType:
        module = sys.modules.get(name)
        if module is not None and Path(module.__file__ or "").parent == BENCH_DIR:
            return module
        if module is not None:  # another top-level module of that name: hide it for this test
            monkeypatch.delitem(sys.modules, name)
        return importlib.import_module(name)

    return load
