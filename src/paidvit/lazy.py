"""Lazy package exports (PEP 562), so that importing a command module stays cheap.

``paidvit --help`` imports every command module, and with it its package's
``__init__``; packages whose names pull in torch export them through
:func:`lazy_exports` instead of importing them eagerly.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_exports(package: str, exports: dict[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` that imports ``exports[name]`` (a submodule) on first use.

    Args:
        package: the package's ``__name__``.
        exports: public name → submodule name relative to the package.
    """

    def __getattr__(name: str) -> Any:
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f".{exports[name]}", package), name)

    return __getattr__
