"""The training and evaluation dataset: exact crops, augmentation, targets (SPEC §4, §5, §7).

A sample is a dict::

    {
        "index": int, "filename": str,
        "plain": View,             # every stage; the weak view when data.paired_views
        "strong": View | None,     # data.paired_views (train): strong view of the same crop
        "rotated": View | None,    # data.se2_view (train): in-plane rotated view
        "theta_rad": float | None, # the angle of "rotated"
    }

where a ``View`` is a dict of tensors with the fields of :class:`~paidvit.data.batch.PoseView`
without the batch dimension: ``image (3, S, S)``, ``crop (3,)``, ``K (3, 3)``,
``dist (5,)``, ``R_cam_obj (3, 3)``, ``t_cam_obj (3,)``, ``U (3,)``, ``r6d (6,)``,
``mask (1, Sm, Sm)``, ``has_mask ()``, ``illum (K,)``, ``keypoints (11, 2)`` (the Tango
keypoints projected with the label pose, in input pixels). :func:`collate_pose_batch`
stacks a list of samples into a :class:`~paidvit.data.batch.PoseBatch`.

Randomness of sample ``i`` in epoch ``e`` comes only from ``(seed, e, i)``, so a sample
is the same whatever the number of workers or processes, and a resumed run sees the
same samples (:meth:`PoseDataset.set_epoch`, or index the dataset with ``(e, i)``).
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch.utils.data import Dataset

from ..config import AugmentConfig, DataConfig
from .speedplus import Camera, SampleRecord

View = dict[str, torch.Tensor]
Sample = dict[str, object]


class PoseDataset(Dataset):
    """SPEED+ samples as crops with exact targets.

    Args:
        records: the samples (e.g. from :func:`paidvit.data.prepare_records`).
        camera: the dataset's camera.
        data_cfg: crop, jitter and view options (``paired_views``, ``se2_view``, ...).
        augment_cfg: photometric augmentation and FPM (training only).
        img_size: input side S in pixels (square).
        patch_size: the backbone's patch size; the mask target is ``4·(S // patch)``.
        mean, std: the backbone's normalisation (3 values each, from timm's data config).
        train: jitter, augmentation and the extra views; False = the test crop (pad
            ``data_cfg.pad``), no augmentation, only the plain view.
        seed: base seed of all randomness.
        rotation_target: ``"apparent"`` or ``"camera"`` (the model's ``rotation_target``).
        depth_ref_m: D_ref of the depth target (the model's ``depth_ref_m``).
        cache: a crop cache folder written by ``paidvit data cache`` (None = raw images;
            default ``data_cfg.cache``).
    """

    def __init__(
        self,
        records: list[SampleRecord],
        camera: Camera,
        *,
        data_cfg: DataConfig,
        augment_cfg: AugmentConfig,
        img_size: int,
        patch_size: int,
        mean: tuple[float, float, float],
        std: tuple[float, float, float],
        train: bool,
        seed: int = 0,
        rotation_target: str = "apparent",
        depth_ref_m: float = 1.0,
        cache: str | Path | None = None,
    ) -> None:
        raise NotImplementedError

    def __len__(self) -> int:
        raise NotImplementedError

    def set_epoch(self, epoch: int) -> None:
        """Epoch used for integer indices (a loader from ``build_loader`` passes it itself)."""
        raise NotImplementedError

    def __getitem__(self, key: int | tuple[int, int]) -> Sample:
        """Sample ``key`` = index, or ``(epoch, index)``."""
        raise NotImplementedError
