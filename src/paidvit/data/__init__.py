"""SPEED+ data: reader, validation, crops, augmentation and loading.

Reading: :func:`open_speedplus` / :func:`read_camera` → :class:`SpeedPlusRoot`, whose
``split(name)`` gives :class:`SampleRecord` s. Validation: :func:`check_dataset`,
:func:`filter_records`, :func:`write_skipped`, :func:`prepare_records`. Samples:
:class:`PoseDataset` (crops, targets, augmentation, paired and rotated views).
Loading: :func:`build_loader` and :func:`collate_pose_batch` → :class:`PoseBatch`.
Crop cache: :func:`build_crop_cache`. Pictures: :func:`write_sample_grid`.

The names are imported on first use, so that ``paidvit --help`` (which imports
:mod:`paidvit.data.cli`) does not load torch and OpenCV.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_EXPORTS: dict[str, str] = {
    "PoseBatch": "batch", "PoseView": "batch",
    "CheckReport": "checks", "Problem": "checks", "check_dataset": "checks",
    "filter_records": "checks", "prepare_records": "checks", "write_skipped": "checks",
    "PoseDataset": "dataset",
    "PoseLoader": "loader", "build_loader": "loader", "collate_pose_batch": "loader",
    "ILLUM_TARGET_NAMES": "photometric", "illum_targets": "photometric",
    "neutral_illum_targets": "photometric",
    "Camera": "speedplus", "SampleRecord": "speedplus", "SpeedPlusRoot": "speedplus",
    "open_speedplus": "speedplus", "read_camera": "speedplus",
    "build_crop_cache": "cache", "write_sample_grid": "show",
}  # fmt: skip
__all__ = [
    "ILLUM_TARGET_NAMES", "Camera", "CheckReport", "PoseBatch", "PoseDataset", "PoseLoader",
    "PoseView", "Problem", "SampleRecord", "SpeedPlusRoot", "build_crop_cache", "build_loader",
    "check_dataset", "collate_pose_batch", "filter_records", "illum_targets",
    "neutral_illum_targets", "open_speedplus", "prepare_records", "read_camera",
    "write_sample_grid", "write_skipped",
]  # fmt: skip


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


if TYPE_CHECKING:
    from .batch import PoseBatch, PoseView
    from .cache import build_crop_cache
    from .checks import (
        CheckReport,
        Problem,
        check_dataset,
        filter_records,
        prepare_records,
        write_skipped,
    )
    from .dataset import PoseDataset
    from .loader import PoseLoader, build_loader, collate_pose_batch
    from .photometric import ILLUM_TARGET_NAMES, illum_targets, neutral_illum_targets
    from .show import write_sample_grid
    from .speedplus import Camera, SampleRecord, SpeedPlusRoot, open_speedplus, read_camera
