"""Helpers for the data tests: datasets over the shared ``speedplus_mini`` root."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import timm  # noqa: F401  before any GL context: importing triton after Mesa's EGL segfaults

from paidvit.config import AugmentConfig, DataConfig
from paidvit.data import PoseDataset, SpeedPlusRoot, open_speedplus

MEAN, STD = (0.5, 0.5, 0.5), (0.25, 0.25, 0.25)


def make_dataset(
    root: SpeedPlusRoot,
    split: str = "train",
    *,
    train: bool = True,
    img_size: int = 128,
    data: dict | None = None,
    augment: AugmentConfig | None = None,
    **kwargs,
) -> PoseDataset:
    """A PoseDataset over ``split`` of ``root`` with DataConfig overrides ``data``."""
    return PoseDataset(
        root.split(split), root.camera, data_cfg=DataConfig(**(data or {})),
        augment_cfg=augment if augment is not None else AugmentConfig(), img_size=img_size,
        patch_size=16, mean=MEAN, std=STD, train=train, **kwargs,
    )  # fmt: skip


@pytest.fixture(scope="session")
def mini(speedplus_mini: Path) -> SpeedPlusRoot:
    return open_speedplus(speedplus_mini)


@pytest.fixture
def broken_copy(speedplus_mini: Path, tmp_path: Path) -> Path:
    """A private copy of the mini root, to corrupt."""
    dst = tmp_path / "root"
    shutil.copytree(speedplus_mini, dst)
    return dst
