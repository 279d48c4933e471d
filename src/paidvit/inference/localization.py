"""Detector-free localisation: the target's box from the model's own mask head.

Pass 1 of the two-pass pipeline. The model sees a square crop of the whole image (side
``max(W, H)``, centred, zero-filled outside, :func:`whole_image_crop`) resized to its
input; its mask logits are upsampled bilinearly to the input resolution, thresholded,
the largest 8-connected component is kept and its box is mapped back to full-image
pixels through the inverse crop affine (:func:`mask_to_box`). Pass 2 then takes the
tight test crop around that box (``crop_from_box(box, pad)``) and predicts the pose.
Variants trained with ``data.wide_crop_prob > 0`` have seen such wide crops.

**Refinement** (``refine`` steps, the config's ``eval.localize_refine``): the mask's box
from a whole image is coarse (a 96-px view of a 640-px image). Each step predicts the
pose on the crop around the current box and replaces the box with the box of the 11
Tango keypoints and the body origin projected with that pose (:func:`pose_box`) — the
very box the box IoU is scored against. From a box near the target this is precise;
from a coarse first box it converges only if the pose head places the target well in
too-wide, off-centre crops, which loose training crops (``data.loose_crop_prob``) are
for (what it gives on the CPU demo: docs/demo.md, E13–E15).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..config_bounds import Interval
from ..data.speedplus import Camera
from ..data.views import BODY_POINTS_M
from ..errors import UserError
from ..geometry import (
    apply_affine,
    box_from_points,
    crop_from_box,
    crop_to_input_affine,
    invert_affine,
    project_points,
)
from ..losses.keypoints import MIN_DEPTH_M
from .images import InputSpec, make_inputs
from .timing import StageTimer

MASK_THRESHOLD = 0.5
"""Default probability above which a mask pixel counts as target."""
THRESHOLD_RANGE = Interval(0.0, 1.0, low_open=True, high_open=True)
"""Valid mask probability thresholds: 0 would take every pixel (the whole image as the box),
1 none."""


def whole_image_box(image_size: tuple[int, int]) -> Tensor:
    """The box ``(4,)`` float64 of the whole image ``[-0.5, W - 0.5] × [-0.5, H - 0.5]``."""
    w, h = image_size
    return torch.tensor([-0.5, -0.5, w - 0.5, h - 0.5], dtype=torch.float64)


def whole_image_crop(image_size: tuple[int, int]) -> Tensor:
    """The pass-1 crop ``(3,)`` float64: the image's centre and side ``max(W, H)``.

    ``image_size`` = (W, H): the square around :func:`whole_image_box` with pad 1, the
    data pipeline's wide training crop.
    """
    return crop_from_box(whole_image_box(image_size), pad=1.0)


def _largest_component_box(binary: np.ndarray) -> tuple[float, float, float, float] | None:
    """Pixel-extent box ``(x1, y1, x2, y2)`` of the largest 8-connected True region, or None."""
    import cv2

    n, _, stats, _ = cv2.connectedComponentsWithStats(binary.astype(np.uint8), connectivity=8)
    if n < 2:
        return None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, w, h = (int(stats[best, k]) for k in range(4))  # left, top, width, height
    return x - 0.5, y - 0.5, x + w - 0.5, y + h - 0.5  # pixel-centre convention


def mask_to_box(
    mask_logits: Tensor,
    crop: Tensor,
    image_size: tuple[int, int] | Sequence[tuple[int, int]],
    out_size: int,
    threshold: float = MASK_THRESHOLD,
) -> tuple[Tensor, Tensor]:
    """Boxes of the target in full-image pixels from mask logits over crops.

    Args:
        mask_logits: ``(B, 1, h, w)`` logits over the crop input (any resolution).
        crop: ``(B, 3)`` the crops the masks cover, full-image pixels.
        image_size: (W, H), or one per image; boxes are clipped to the image.
        out_size: the crop input side S; the logits are upsampled to ``S × S`` first.
        threshold: probability threshold.
    Returns:
        ``boxes (B, 4)`` float64 ``(x1, y1, x2, y2)`` (NaN where nothing was found) and
        ``found (B,)`` bool.
    """
    if not THRESHOLD_RANGE.contains(threshold):
        raise UserError(
            f"mask threshold must be {THRESHOLD_RANGE.describe(False)}, got {threshold}"
        )
    B = mask_logits.shape[0]
    sizes = [image_size] * B if isinstance(image_size[0], int) else list(image_size)
    prob = torch.sigmoid(
        F.interpolate(mask_logits.float(), size=(out_size, out_size), mode="bilinear")
    )  # (B, 1, S, S)
    binary = (prob[:, 0] > threshold).cpu().numpy()  # (B, S, S)
    boxes = torch.full((B, 4), float("nan"), dtype=torch.float64)
    found = torch.zeros(B, dtype=torch.bool)
    input_to_image = invert_affine(crop_to_input_affine(crop.to(torch.float64).cpu(), out_size))
    for b in range(B):
        box_in = _largest_component_box(binary[b])
        if box_in is None:
            continue
        corners = torch.tensor(box_in, dtype=torch.float64).view(2, 2)  # (2, 2) in input px
        uv = apply_affine(input_to_image[b], corners)  # (2, 2) full-image px
        boxes[b] = box_from_points(uv, sizes[b])
        found[b] = True
    return boxes, found


@dataclass
class Localization:
    """Result of :func:`localize` for B images.

    Attributes:
        boxes: ``(B, 4)`` float64 ``(x1, y1, x2, y2)`` full-image pixels: the refined boxes
            (refinement starts from the whole image where the mask found nothing), else the
            mask's (NaN where not found).
        found: ``(B,)`` bool, whether the mask had any pixel above the threshold.
        crops: ``(B, 3)`` float64 the pass-1 crops (whole image).
        mask_boxes: ``(B, 4)`` the mask's boxes before refinement (NaN where not found).
    """

    boxes: Tensor
    found: Tensor
    crops: Tensor
    mask_boxes: Tensor


def keypoint_box(R_cam_obj: Tensor, t_cam_obj: Tensor, camera: Camera) -> Tensor:
    """Boxes ``(B, 4)`` float64 of the 11 Tango keypoints and the body origin seen with
    poses ``(R (B, 3, 3), t (B, 3))`` through ``camera`` (distorted), clipped to the image:
    the ground-truth box of the box IoU when the pose is the label's. A predicted pose's
    points are kept at least :data:`~paidvit.losses.keypoints.MIN_DEPTH_M` in front of the
    camera (a label pose's always are)."""
    x_cam = BODY_POINTS_M @ R_cam_obj.to(torch.float64).transpose(-1, -2)
    x_cam = x_cam + t_cam_obj.to(torch.float64)[:, None]  # (B, 12, 3)
    x_cam = torch.cat((x_cam[..., :2], x_cam[..., 2:].clamp_min(MIN_DEPTH_M)), dim=-1)
    uv = project_points(x_cam, camera.K, camera.dist)  # (B, 12, 2)
    return box_from_points(uv, camera.image_size)


def pose_box(
    model: nn.Module,
    images: Sequence[np.ndarray],
    boxes: Tensor,
    camera: Camera,
    spec: InputSpec,
    pad: float,
) -> Tensor:
    """One refinement step: the keypoint boxes ``(B, 4)`` of the poses predicted on the
    crops ``crop_from_box(boxes, pad)`` (no rotation ensemble)."""
    from .predictor import estimate_poses  # the predictor builds on this module

    est = estimate_poses(model, images, boxes, camera.K[None], camera.dist[None], spec, pad=pad)
    return keypoint_box(est.R_cam_obj, est.t_cam_obj, camera)


NO_MASK_HEAD = (
    "this model variant has no mask head (model.mask_head: false), so it cannot find the "
    "target by itself; give the box with --bbox x1,y1,x2,y2 (Python: bbox=...)"
)


def require_mask_head(model: nn.Module) -> None:
    """Raise :class:`UserError` when the model cannot localise (no mask head)."""
    if getattr(model, "mask_head", None) is None:
        raise UserError(NO_MASK_HEAD)


@torch.no_grad()
def localize(
    model: nn.Module,
    images: Sequence[np.ndarray],
    spec: InputSpec,
    *,
    threshold: float = MASK_THRESHOLD,
    timer: StageTimer | None = None,
    refine: int = 0,
    camera: Camera | None = None,
    pad: float = 1.2,
) -> Localization:
    """Pass 1 for a batch: boxes of the target in B grey images ``(H, W)`` ``[0, 1]``.

    The model (a :class:`~paidvit.models.PaidViT` or anything with its interface, in eval
    mode) runs once on the whole-image crops with ``with_mask=True``, then ``refine``
    times on the crops (side ``pad`` × the box's) around the current boxes
    (:func:`pose_box`; needs the images' ``camera``). ``timer`` (optional) records the
    stages ``pass1`` (crop + forward), ``mask_to_box`` and ``refine``.
    """
    require_mask_head(model)
    if refine and camera is None:
        raise ValueError("refining the boxes needs the images' camera")
    device = next(model.parameters()).device
    timer = timer or StageTimer(device)
    sizes = [(int(g.shape[1]), int(g.shape[0])) for g in images]
    crops = torch.stack([whole_image_crop(s) for s in sizes])  # (B, 3)
    with timer("pass1"):
        x = make_inputs(images, crops, spec).to(device)
        out = model(x, with_mask=True, with_aux=False)
    if out.mask_logits is None:
        raise UserError(NO_MASK_HEAD)
    with timer("mask_to_box"):
        mask_boxes, found = mask_to_box(out.mask_logits, crops, sizes, spec.img_size, threshold)
    boxes = mask_boxes
    if refine:
        whole = torch.stack([whole_image_box(s) for s in sizes])
        boxes = torch.where(found[:, None], mask_boxes, whole)
        with timer("refine"):
            for _ in range(refine):
                boxes = pose_box(model, images, boxes, camera, spec, pad)  # type: ignore[arg-type]
    return Localization(boxes=boxes, found=found, crops=crops, mask_boxes=mask_boxes)


class MaskBoxSource:
    """The ``mask`` box source of ``paidvit evaluate`` and ``submit``
    (:class:`paidvit.eval.boxes.BoxSource`): no labels.

    Boxes from :func:`localize` (``refine`` steps with ``camera``, ``pad``); where the
    mask finds nothing, the whole image (so the pose is still predicted, and the box IoU
    records the miss), refined like the others. ``missed`` counts those.
    """

    name = "mask"
    description = "the model's own boxes from its two-pass mask-head localisation, no labels"

    def __init__(
        self,
        model: nn.Module,
        spec: InputSpec,
        threshold: float = MASK_THRESHOLD,
        *,
        refine: int = 0,
        camera: Camera | None = None,
        pad: float = 1.2,
    ):
        require_mask_head(model)
        self.model, self.spec, self.threshold = model, spec, threshold
        self.refine, self.camera, self.pad = refine, camera, pad
        self.missed = 0

    def boxes(self, records: Sequence[object], images: Sequence[np.ndarray]) -> Tensor:
        """Boxes ``(B, 4)`` float64 for B grey images (``records`` are not used)."""
        loc = localize(self.model, images, self.spec, threshold=self.threshold,
                       refine=self.refine, camera=self.camera, pad=self.pad)  # fmt: skip
        self.missed += int((~loc.found).sum())
        if self.refine:
            return loc.boxes
        whole = torch.stack([whole_image_box((g.shape[1], g.shape[0])) for g in images])
        return torch.where(loc.found[:, None], loc.boxes, whole)
