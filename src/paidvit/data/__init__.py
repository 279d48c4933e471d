"""SPEED+ data: reader, validation, crops, augmentation and loading.

Reading: :func:`open_speedplus` / :func:`read_camera` → :class:`SpeedPlusRoot`, whose
``split(name)`` gives :class:`SampleRecord` s. Validation: :func:`check_dataset`,
:func:`filter_records`, :func:`write_skipped`, :func:`prepare_records`. Samples:
:class:`PoseDataset` (crops, targets, augmentation, paired and rotated views).
Loading: :func:`build_loader` and :func:`collate_pose_batch` → :class:`PoseBatch`.
"""

from .batch import PoseBatch, PoseView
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
from .speedplus import Camera, SampleRecord, SpeedPlusRoot, open_speedplus, read_camera

__all__ = [
    "ILLUM_TARGET_NAMES",
    "Camera",
    "CheckReport",
    "PoseBatch",
    "PoseDataset",
    "PoseLoader",
    "PoseView",
    "Problem",
    "SampleRecord",
    "SpeedPlusRoot",
    "build_loader",
    "check_dataset",
    "collate_pose_batch",
    "filter_records",
    "illum_targets",
    "neutral_illum_targets",
    "open_speedplus",
    "prepare_records",
    "read_camera",
    "write_skipped",
]
