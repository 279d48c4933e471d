"""The unlabelled crops ``paidvit adapt`` trains on: a domain's images, the base model's boxes.

The images are listed from the domain's folder (:func:`paidvit.data.unlabelled.list_domain_images`;
the label file is never opened) and, with ``adapt.images``, a seeded subset is taken.
Their boxes come from a label-free source (the base model's two-pass ``mask`` boxes, or
a boxes ``file``) and the base model predicts a pose for each
(:func:`paidvit.eval.unlabelled.predict_poses`). The views are built by the training's
own :class:`~paidvit.data.PoseDataset` (jitter, augmentation, weak and SE(2) views) from
records whose "label" is that base prediction and whose outline comes from the box
(:class:`BoxOutlineSource`, ``adapt.box_outline``): the unsupervised objective reads no
label, the pose only fills the view's target fields, which every term of the adaptation
leaves unread.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

from ..config import Config
from ..data import PoseDataset, SampleRecord
from ..data.images import ImageSource
from ..data.sources import OpenedSample, RawSource
from ..data.speedplus import Camera
from ..data.unlabelled import ImageRecord
from ..data.views import Outline, ViewGeometry
from ..models import PaidViT, backbone_mean_std


def image_subset(listing: Sequence[ImageRecord], count: int | None, seed: int) -> list[ImageRecord]:
    """``count`` images of ``listing`` drawn without replacement with ``seed`` (in listing
    order), or all of them when ``count`` is None or not smaller."""
    if count is None or count >= len(listing):
        return list(listing)
    rows = np.sort(np.random.default_rng(seed).choice(len(listing), size=count, replace=False))
    return [listing[int(i)] for i in rows]


@dataclass(frozen=True)
class UnlabelledCrops:
    """The base model's view of N unlabelled images.

    Attributes:
        records: N records; their pose is the base model's prediction, not a label.
        boxes: file name → ``(4,)`` float64 full-image box.
        box_source: the source's name (``mask`` or ``file``).
    """

    records: list[SampleRecord]
    boxes: dict[str, Tensor]
    box_source: str


def base_crops(images: Sequence[ImageRecord], poses) -> UnlabelledCrops:
    """Records and boxes from ``poses`` (:class:`~paidvit.eval.unlabelled.PosePredictions`
    of ``images``, same order)."""
    records = [
        SampleRecord(domain=img.domain, filename=img.filename, image_path=img.image_path,
                     mask_path=None, q_wxyz=tuple(map(float, q)), t_cam_obj_m=tuple(map(float, t)),
                     entry=i)  # type: ignore[arg-type]
        for i, (img, q, t) in enumerate(zip(images, poses.q_pred, poses.t_pred, strict=True))
    ]  # fmt: skip
    boxes = {img.filename: torch.from_numpy(poses.boxes[i]) for i, img in enumerate(images)}
    return UnlabelledCrops(records, boxes, poses.box_source)


ELLIPSE_POINTS = 64
"""Points of the inscribed-ellipse outline (its box in a turned frame is within 0.12 % of
the exact ellipse's)."""


def box_outline_points(box: Tensor, kind: str) -> Tensor:
    """``(N, 2)`` float64 outline of a full-image box ``(x1, y1, x2, y2)``: its 4 corners
    (``kind="corners"``) or :data:`ELLIPSE_POINTS` points of the inscribed ellipse
    (``"ellipse"``, which touches the four sides: its unturned box is the box)."""
    x1, y1, x2, y2 = box.tolist()
    if kind == "corners":
        return torch.tensor([[x1, y1], [x2, y1], [x2, y2], [x1, y2]], dtype=torch.float64)
    angle = torch.arange(ELLIPSE_POINTS, dtype=torch.float64) * (2 * math.pi / ELLIPSE_POINTS)
    centre = torch.tensor([(x1 + x2) / 2, (y1 + y2) / 2], dtype=torch.float64)
    radii = torch.tensor([(x2 - x1) / 2, (y2 - y1) / 2], dtype=torch.float64)
    return centre + radii * torch.stack((angle.cos(), angle.sin()), dim=-1)


class BoxOutlineSource(RawSource):
    """:class:`~paidvit.data.sources.RawSource` whose target outline comes from a given
    box alone (:func:`box_outline_points`; no mask, no keypoints: nothing that needs a
    label)."""

    def __init__(
        self, camera: Camera, boxes: Mapping[str, Tensor], reduced_decode: bool,
        outline: str = "ellipse", region_decode: bool = True,
    ) -> None:  # fmt: skip
        super().__init__(camera, reduced_decode, rotated_views=True, region_decode=region_decode)
        self.boxes, self.outline = boxes, outline

    def open(self, record: SampleRecord, R_cam_obj: Tensor, t_cam_obj: Tensor) -> OpenedSample:
        points = box_outline_points(self.boxes[record.filename], self.outline)

        def images(geoms: list[ViewGeometry], out_size: int) -> list[ImageSource]:
            return [self.decode(record, geoms, out_size)] * len(geoms)

        return OpenedSample(Outline(points, 0.0, from_mask=False), None, images)


def adapt_dataset(model: PaidViT, cfg: Config, crops: UnlabelledCrops, camera: Camera):
    """The training-mode :class:`PoseDataset` of the crops: the weak view when
    ``adapt.ppc > 0``, the SE(2) view when ``adapt.se2 > 0``, tight crops only."""
    mean, std = backbone_mean_std(cfg.model.backbone)
    data_cfg = replace(cfg.data, paired_views=cfg.adapt.ppc > 0, se2_view=cfg.adapt.se2 > 0,
                       wide_crop_prob=0.0, cache=None)  # fmt: skip
    dataset = PoseDataset(
        crops.records, camera, data_cfg=data_cfg, augment_cfg=cfg.augment,
        img_size=model.img_size, patch_size=model.patch_size, mean=mean, std=std, train=True,
        seed=cfg.adapt.seed, rotation_target=model.rotation_target,
        depth_ref_m=model.depth_ref_m,
    )  # fmt: skip
    dataset.source = BoxOutlineSource(camera, crops.boxes, data_cfg.reduced_decode,
                                      cfg.adapt.box_outline, data_cfg.region_decode)  # fmt: skip
    return dataset


def step_keys(step: int, batch_size: int, count: int, seed: int) -> list[tuple[int, int]]:
    """Dataset keys ``(epoch, index)`` of adaptation step ``step`` (0-based): the images in
    a seeded permutation per epoch, ``batch_size`` a step, so any step is known without
    replaying the earlier ones (a resumed run sees the same batches)."""
    keys = []
    for position in range(step * batch_size, (step + 1) * batch_size):
        epoch, offset = divmod(position, count)
        order = np.random.default_rng([seed, epoch]).permutation(count)
        keys.append((epoch, int(order[offset])))
    return keys
