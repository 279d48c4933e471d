"""Work functions for the renderer-pool tests: importable by spawned processes."""

from __future__ import annotations

import os


def square_or_die(task: tuple[int, str | None]) -> int:
    """``value**2``; with a flag path the process dies the first time (the flag marks it),
    with ``"always"`` every time."""
    value, flag = task
    if flag == "always" or (flag is not None and not os.path.exists(flag)):
        if flag != "always":
            open(flag, "w").close()  # noqa: SIM115  the flag only needs to exist
        os._exit(3)  # a hard death, as a crash in the GL driver
    return value * value
