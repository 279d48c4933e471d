"""The training and evaluation dataset: exact crops, augmentation, targets.

Conventions: docs/conventions.md §4, §5, §7.

A sample is a dict::

    {
        "index": int, "filename": str,
        "plain": View,             # every stage: the fully augmented view (the supervised one)
        "weak": View | None,       # data.paired_views (train): weak view of the same crop
        "rotated": View | None,    # data.se2_view (train): in-plane rotated view (full aug)
        "theta_rad": float | None, # the angle of "rotated"
    }

where a ``View`` is a dict of tensors with the fields of :class:`~paidvit.data.batch.PoseView`
without the batch dimension: ``image (3, S, S)``, ``crop (3,)``, ``K (3, 3)``,
``dist (5,)``, ``R_cam_obj (3, 3)``, ``t_cam_obj (3,)``, ``U (3,)``, ``r6d (6,)``,
``mask (1, Sm, Sm)``, ``has_mask ()``, ``illum (K,)``, ``keypoints (11, 2)`` (the Tango
keypoints projected with the label pose, in input pixels). :func:`collate_pose_batch`
stacks a list of samples into a :class:`~paidvit.data.batch.PoseBatch`.

Augmentation per view (training): the plain and the rotated view carry the full
augmentation (``augment``) in every stage, so the supervised terms and the illumination
head see the same distribution with or without the consistency views; the weak view,
added by ``data.paired_views`` as the L_ppc teacher, carries the mild
:func:`~paidvit.data.photometric.weak_augment_config`.

With ``augment_on_device`` the training views are not augmented here: ``image`` is the
warped crop ``(1, S, S)`` uint8 and the view also carries its drawn augmentation
(``params``, ``noise_seeds``, ``motion_kernel`` and, when FPM can fire, ``partner``, see
:func:`~paidvit.data.gpu_augment.pack_view_augment`) and ``pose (15,)`` float64, the crop
and label pose from which the device computes ``U``, ``r6d`` and ``keypoints`` (NaN until
then); ``illum`` already holds the targets. :meth:`PoseDataset.device_augment` completes a
batch on the training device.

Randomness of sample ``i`` in epoch ``e`` comes only from ``(seed, e, i)``, so a sample
is the same whatever the number of workers or processes, and a resumed run sees the
same samples (:meth:`PoseDataset.set_epoch`, or index the dataset with ``(e, i)``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from ..config import AugmentConfig, DataConfig
from ..errors import UserError
from ..geometry import RotationTarget, encode_pose, speedplus_label_to_pose
from .fpm import PARTNER_REDUCTION, partner_pixels
from .gpu_augment import DeviceAugment, motion_kernel_size, pack_view_augment
from .images import mask_target, read_gray, warp
from .mask_index import MaskIndex
from .photometric import (
    ViewAugment,
    apply_view_augment,
    draw_view_augment,
    neutral_illum_targets,
    weak_augment_config,
)
from .sources import RawSource, SampleSource
from .speedplus import Camera, SampleRecord
from .streams import SampleStreams
from .thumb_index import ThumbIndex
from .views import KEYPOINTS_M, ViewGeometry, draw_jitter, points_in_input, view_geometry

logger = logging.getLogger(__name__)

View = dict[str, torch.Tensor]
Sample = dict[str, object]

_IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
_TRUE, _FALSE = torch.tensor(True), torch.tensor(False)
_NAN_TARGETS = [
    {"U": torch.full((3,), math.nan), "r6d": torch.full((6,), math.nan),
     "keypoints": torch.full((11, 2), math.nan)} for _ in range(2)
]  # fmt: skip
"""The pose targets of the device path's views until the device computes them (shared)."""
_STREAMS = ("geometry", "partner", "plain", "weak", "rotated")
"""The independent random streams of one sample, spawned from (seed, epoch, index)."""


def _stream(streams: SampleStreams, name: str) -> np.random.Generator:
    """Stream ``name`` of a sample (child k of its ``SeedSequence``), made only when used:
    an unused stream changes no other."""
    return streams(_STREAMS.index(name))


def _extra_images(folder: str) -> list[Path]:
    path = Path(folder)
    files = sorted(p for p in path.glob("*") if p.suffix.lower() in _IMAGE_SUFFIXES)
    if not files:
        raise UserError(f"augment.fpm.extra_dir: no .jpg/.png images in {path}")
    return files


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
        mask_index: the split's mask index (raw images; None = decode the PNG masks).
        thumb_index: the split's thumbnail index (raw images; None = decode the FPM
            partners' JPEGs).
        mask_targets: build the views' mask targets (False: ``mask`` is zeros and
            ``has_mask`` False; the crop still comes from the mask).
        rotated_mask: build the SE(2) view's mask target too (False: as without mask
            targets, for that view only). Training leaves it out: the mask head runs on
            the plain view only (:mod:`paidvit.losses.objective`); ``data show`` draws it.
        augment_on_device: ship the training views' drawn augmentation instead of
            applying it (see the module docstring).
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
        rotation_target: RotationTarget = "apparent",
        depth_ref_m: float = 1.0,
        cache: str | Path | None = None,
        mask_index: MaskIndex | None = None,
        thumb_index: ThumbIndex | None = None,
        mask_targets: bool = True,
        rotated_mask: bool = True,
        augment_on_device: bool = False,
    ) -> None:
        if len(mean) != 3 or len(std) != 3:
            raise ValueError("mean and std need 3 values each (three identical channels)")
        self.records = list(records)
        self.camera = camera
        self.data_cfg, self.augment_cfg = data_cfg, augment_cfg
        self.img_size, self.mask_size = img_size, 4 * (img_size // patch_size)
        self.train, self.seed, self.epoch = train, seed, 0
        self.rotation_target, self.depth_ref_m = rotation_target, depth_ref_m
        self.paired = train and data_cfg.paired_views
        self.rotated = train and data_cfg.se2_view
        self._rotated_mask = rotated_mask
        self._mean = np.asarray(mean, dtype=np.float32).reshape(3, 1, 1)
        self._std = np.asarray(std, dtype=np.float32).reshape(3, 1, 1)
        self._weak_cfg = weak_augment_config(augment_cfg)
        q = torch.tensor([r.q_wxyz for r in self.records], dtype=torch.float64).view(-1, 4)
        t = torch.tensor([r.t_cam_obj_m for r in self.records], dtype=torch.float64).view(-1, 3)
        self._R, self._t = speedplus_label_to_pose(q, t)
        self._extra = _extra_images(augment_cfg.fpm.extra_dir) if augment_cfg.fpm.extra_dir else []
        self.on_device = augment_on_device and train and augment_cfg.enabled
        self._kernel = motion_kernel_size(augment_cfg.motion_blur.high, augment_cfg.motion_blur.low)
        self._fpm_possible = augment_cfg.fpm.p > 0 and augment_cfg.fpm.lambda_max > 0
        # the tensors every view shares (collation copies them into each batch)
        self._K32, self._dist32 = camera.K.to(torch.float32), camera.dist.to(torch.float32)
        self._no_mask = torch.zeros(1, self.mask_size, self.mask_size)
        self._no_partner = torch.zeros(img_size, img_size, dtype=torch.uint8)
        cache = cache if cache is not None else data_cfg.cache
        self.source: SampleSource = self._open_source(cache, mask_index, thumb_index, mask_targets)

    def _open_source(
        self,
        cache: str | Path | None,
        mask_index: MaskIndex | None,
        thumb_index: ThumbIndex | None,
        mask_targets: bool,
    ) -> SampleSource:
        if cache is None:
            return RawSource(self.camera, self.data_cfg.reduced_decode, self.rotated, mask_index,
                             mask_targets, thumb_index,
                             region_decode=self.data_cfg.region_decode)  # fmt: skip
        from .cache import CacheSource

        source = CacheSource(cache, self.records, self.camera, self.data_cfg.reduced_decode,
                             mask_targets, region_decode=self.data_cfg.region_decode)  # fmt: skip
        pad = self.data_cfg.train_pad_min if self.train else self.data_cfg.pad
        needed = math.ceil(self.img_size * source.region / pad)
        if source.size < needed:
            logger.warning("%s: regions stored at %d px; crops at pad %.2f need %d px for the "
                           "input's full resolution (views will be slightly blurred)",
                           cache, source.size, pad, needed)  # fmt: skip
        return source

    def __len__(self) -> int:
        return len(self.records)

    def set_epoch(self, epoch: int) -> None:
        """Epoch used for integer indices (a loader from ``build_loader`` passes it itself)."""
        self.epoch = epoch

    def _view_cfgs(self) -> tuple[AugmentConfig | None, AugmentConfig | None]:
        """(plain and rotated, weak) augmentation; None = unaugmented."""
        if not (self.train and self.augment_cfg.enabled):
            return None, None
        return self.augment_cfg, self._weak_cfg

    def __getitem__(self, key: int | tuple[int, int]) -> Sample:
        """Sample ``key`` = index, or ``(epoch, index)``."""
        epoch, index = key if isinstance(key, tuple) else (self.epoch, key)
        record = self.records[index]
        streams = SampleStreams((self.seed, epoch, index))
        R, t = self._R[index], self._t[index]
        opened = self.source.open(record, R, t)
        jitter = draw_jitter(_stream(streams, "geometry"), self.data_cfg, self.train)
        geoms = [view_geometry(R, t, opened.outline, jitter, self.camera, rotated=False)]
        if self.rotated:
            geoms.append(view_geometry(R, t, opened.outline, jitter, self.camera, rotated=True))
        sources = opened.images(geoms, self.img_size)
        pixels = [warp(src, g.image_to_input(self.img_size), self.img_size)
                  for src, g in zip(sources, geoms, strict=True)]  # fmt: skip
        targets = self._targets(geoms, opened.mask)
        full_cfg, weak_cfg = self._view_cfgs()
        partner = self._partner(_stream(streams, "partner")) if self._fpm_possible else None
        sample: Sample = {"index": index, "filename": record.filename, "weak": None,
                          "rotated": None, "theta_rad": None}  # fmt: skip
        sample["plain"] = self._view(
            pixels[0], geoms[0], targets[0], full_cfg, _stream(streams, "plain"), partner
        )
        if self.paired:
            sample["weak"] = self._view(pixels[0], geoms[0], targets[0], weak_cfg,
                                        _stream(streams, "weak"), partner)  # fmt: skip
        if self.rotated:
            sample["rotated"] = self._view(pixels[1], geoms[1], targets[1], full_cfg,
                                           _stream(streams, "rotated"), partner)  # fmt: skip
            sample["theta_rad"] = geoms[1].theta_rad
        return sample

    def _partner(self, rng: np.random.Generator) -> _Partner:
        """The FPM partner image, decoded only if a view's FPM fires."""
        j = int(rng.integers(len(self._extra) or len(self.records)))
        if self._extra:
            return _Partner(lambda: read_gray(self._extra[j], PARTNER_REDUCTION).pixels)
        return _Partner(lambda: self.source.partner(self.records[j]))

    def pose_targets(self, crop: Tensor, R_cam_obj: Tensor, t_cam_obj: Tensor) -> dict[str, Tensor]:
        """``U (V, 3)``, ``r6d (V, 6)`` and ``keypoints (V, 11, 2)`` float32 of V views'
        ``crop (V, 3)`` and label poses, float64 (on any device)."""
        V, device = crop.shape[0], crop.device
        K = self.camera.K.to(device).expand(V, 3, 3)
        dist = self.camera.dist.to(device).expand(V, 5)
        U, r6d = encode_pose(R_cam_obj, t_cam_obj, K, dist, crop, self.depth_ref_m,
                             self.rotation_target)  # fmt: skip
        keypoints = points_in_input(KEYPOINTS_M.to(device), R_cam_obj, t_cam_obj, K, dist, crop,
                                    self.img_size)  # (V, 11, 2)  # fmt: skip
        return {"U": U.float(), "r6d": r6d.float(), "keypoints": keypoints.float()}

    def _targets(self, geoms: list[ViewGeometry], mask) -> list[View]:
        """Label, target and mask tensors of each view (float32); on the device path the
        pose targets are NaN and ``pose`` holds what the device computes them from."""
        V = len(geoms)
        pose = np.stack([np.concatenate((g.crop.numpy(), g.R_cam_obj.numpy().ravel(),
                                         g.t_cam_obj.numpy())) for g in geoms])  # fmt: skip
        if self.on_device:
            per_view = _NAN_TARGETS
        else:
            p = torch.from_numpy(pose)  # (V, 15) float64: crop, R_cam_obj, t_cam_obj
            targets = self.pose_targets(p[:, :3], p[:, 3:12].reshape(V, 3, 3), p[:, 12:])
            per_view = [{k: v[i] for k, v in targets.items()} for i in range(V)]
        labels = pose.astype(np.float32)
        out = []
        for i, g in enumerate(geoms):
            view = {"crop": torch.from_numpy(labels[i, :3]), "K": self._K32,
                    "dist": self._dist32, "R_cam_obj": torch.from_numpy(labels[i, 3:12]).view(3, 3),
                    "t_cam_obj": torch.from_numpy(labels[i, 12:]), **per_view[i]}  # fmt: skip
            if mask is None or (i == 1 and not self._rotated_mask):  # view 1: the SE(2) view
                view["mask"], view["has_mask"] = self._no_mask, _FALSE
            else:
                A = g.image_to_input(self.img_size)
                target = mask_target(mask, A, self.img_size, self.mask_size)
                view["mask"], view["has_mask"] = torch.from_numpy(target[None]), _TRUE
            if self.on_device:
                view["pose"] = torch.from_numpy(pose[i])
            out.append(view)
        return out

    def device_augment(self) -> DeviceAugment | None:
        """What applies the shipped augmentation to a batch on the device (None when the
        views arrive augmented)."""
        if not self.on_device:
            return None
        mean, std = self._mean.ravel().tolist(), self._std.ravel().tolist()
        return DeviceAugment(tuple(mean), tuple(std), self.augment_cfg.fpm.window,
                             self.pose_targets)  # fmt: skip

    def _view(
        self,
        pixels: np.ndarray,
        geom: ViewGeometry,
        targets: View,
        cfg: AugmentConfig | None,
        rng: np.random.Generator,
        partner: _Partner | None,
    ) -> View:
        if cfg is None:
            image, illum = pixels.astype(np.float32) / np.float32(255.0), neutral_illum_targets()
        else:
            shape = (self.img_size, self.img_size)
            aug = draw_view_augment(cfg, rng, geom.box_in_input(self.img_size), shape)
            illum = aug.illum()
            if self.on_device:
                return {
                    **targets,
                    **self._pending(pixels, aug, partner),
                    "illum": torch.from_numpy(illum),
                }
            image = apply_view_augment(pixels.astype(np.float32) / np.float32(255.0), aug, partner,
                                       cfg.fpm.window)  # fmt: skip
        normalised = (image[None] - self._mean) / self._std  # (3, S, S)
        return {**targets, "image": torch.from_numpy(normalised), "illum": torch.from_numpy(illum)}

    def _pending(self, pixels: np.ndarray, aug: ViewAugment, partner: _Partner | None) -> View:
        """The uint8 crop and its packed draw (``partner`` decoded only if FPM fires)."""
        view = {k: torch.from_numpy(v) for k, v in pack_view_augment(aug, self._kernel).items()}
        view["image"] = torch.from_numpy(pixels)[None]  # (1, S, S) uint8
        if self._fpm_possible:
            fires = "fpm" in aug.applied
            view["partner"] = partner.resized(pixels.shape) if fires else self._no_partner
        return view


class _Partner:
    """One sample's FPM partner: ``partner()`` the image, decoded on first use;
    ``resized(shape)`` it resized to a crop (:func:`~paidvit.data.fpm.partner_pixels`),
    ``(H, W)`` uint8 tensor, once for all the sample's views."""

    def __init__(self, decode: Callable[[], np.ndarray]) -> None:
        self._decode, self._image, self._resized = decode, None, {}

    def __call__(self) -> np.ndarray:
        if self._image is None:
            self._image = self._decode()
        return self._image

    def resized(self, shape: tuple[int, int]) -> Tensor:
        if shape not in self._resized:
            self._resized[shape] = torch.from_numpy(partner_pixels(self(), shape))
        return self._resized[shape]
