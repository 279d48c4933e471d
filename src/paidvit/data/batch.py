"""The batch structure shared by the data pipeline, the model's training step and the losses.

One :class:`PoseView` holds a batch of crops with their exact targets; a
:class:`PoseBatch` holds the plain view (fully augmented, the supervised one) and, when
the config asks (G3), the weak photometric view of the same geometric crop (the L_ppc
teacher) and the in-plane rotated view (for L_se2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import torch
from torch import Tensor


@dataclass
class PendingAugment:
    """A batch of views' photometric augmentation, drawn by the workers, and their pose
    targets, still to compute on the training device (:mod:`paidvit.data.gpu_augment`).

    Attributes:
        params: ``(B, P)`` float64 packed draws (``gpu_augment.SLOTS``); stays on the host,
            where the rows each transform fires on are read without a device sync.
        noise_seeds: ``(B, 2)`` int64 seeds of the Gaussian and ISO noise fields (host).
        motion_kernel: ``(B, k, k)`` float32 motion-blur kernels (zeros where it does not fire).
        partner: ``(B, H, W)`` uint8 FPM partner images at the crop size, or None when the
            dataset cannot draw FPM.
        pose: ``(B, 15)`` float64 ``crop (3), R_cam_obj (9), t_cam_obj (3)`` from which the
            device computes ``U``, ``r6d`` and ``keypoints`` (NaN until then), or None.
    """

    params: Tensor
    noise_seeds: Tensor
    motion_kernel: Tensor
    partner: Tensor | None = None
    pose: Tensor | None = None

    def _map(self, fn: Callable[[Tensor], Tensor]) -> PendingAugment:
        """``fn`` on the tensors the device needs (``params`` and ``noise_seeds`` stay)."""

        def m(x):
            return None if x is None else fn(x)

        return replace(self, motion_kernel=fn(self.motion_kernel), partner=m(self.partner),
                       pose=m(self.pose))  # fmt: skip


@dataclass
class PoseView:
    """A batch of B crops of one kind of view, with exact targets for that crop.

    Attributes:
        image: ``(B, 3, H, W)`` float, three identical channels normalised with the
            backbone's mean/std; while ``pending`` is set, ``(B, 1, H, W)`` uint8 warped
            pixels instead.
        crop: ``(B, 3)`` ``(crop_cx, crop_cy, s)`` in full-image pixels.
        K: ``(B, 3, 3)`` intrinsics of the (possibly rotated) full image.
        dist: ``(B, 5)`` OpenCV distortion ``(k1, k2, p1, p2, k3)``.
        R_cam_obj: ``(B, 3, 3)``; t_cam_obj: ``(B, 3)`` metres — the label pose of this view.
        U: ``(B, 3)`` and r6d: ``(B, 6)`` — :func:`paidvit.geometry.encode_pose` targets.
        mask: ``(B, 1, Hm, Wm)`` float in {0, 1}, Hm = 4 × patch grid.
        has_mask: ``(B,)`` bool — False where the dataset has no mask for the image.
        illum: ``(B, K)`` illumination targets of the augmentation applied, in [0, 1].
        keypoints: ``(B, 11, 2)`` the Tango keypoints projected with the label pose, in
            input pixels (for overlays and checks), or None.
        pending: the photometric augmentation still to apply on the training device
            (``data.augment_device``), or None once ``image`` is the model's input.
    """

    image: Tensor
    crop: Tensor
    K: Tensor
    dist: Tensor
    R_cam_obj: Tensor
    t_cam_obj: Tensor
    U: Tensor
    r6d: Tensor
    mask: Tensor
    has_mask: Tensor
    illum: Tensor
    keypoints: Tensor | None = None
    pending: PendingAugment | None = None

    def _map(self, fn: Callable[[Tensor], Tensor]) -> PoseView:
        values = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "pending"}
        mapped = {k: None if v is None else fn(v) for k, v in values.items()}
        pending = None if self.pending is None else self.pending._map(fn)
        return replace(self, **mapped, pending=pending)

    def to(self, device: torch.device | str, non_blocking: bool = False) -> PoseView:
        return self._map(lambda x: x.to(device, non_blocking=non_blocking))

    def pin_memory(self) -> PoseView:
        """Called by the DataLoader's pin-memory thread."""
        return self._map(lambda x: x.pin_memory())


@dataclass
class PoseBatch:
    """Everything one training or evaluation step consumes.

    Attributes:
        plain: the view every stage uses, with the full photometric augmentation; the
            supervised terms, the mask and the illumination head learn from it.
        weak: the weakly augmented view of exactly the same geometric crop as ``plain``
            (same crop, labels and mask; other pixels and illum), the L_ppc teacher, or None.
        rotated: the view rotated in-plane by ``theta_rad`` about the principal point,
            with its own exact labels (``R' = Rz(θ) R``, ``t' = Rz(θ) t``), or None.
        theta_rad: ``(B,)`` the in-plane angle of ``rotated``, or None.
        index: ``(B,)`` int64 sample indices in the dataset.
        filenames: the B image file names.
    """

    plain: PoseView
    weak: PoseView | None = None
    rotated: PoseView | None = None
    theta_rad: Tensor | None = None
    index: Tensor | None = None
    filenames: list[str] | None = None

    def _map(self, fn: Callable[[Tensor], Tensor]) -> PoseBatch:
        def m(x):
            return None if x is None else x._map(fn) if isinstance(x, PoseView) else fn(x)

        return PoseBatch(
            plain=self.plain._map(fn),
            weak=m(self.weak),
            rotated=m(self.rotated),
            theta_rad=m(self.theta_rad),
            index=m(self.index),
            filenames=self.filenames,
        )

    def to(self, device: torch.device | str, non_blocking: bool = False) -> PoseBatch:
        return self._map(lambda x: x.to(device, non_blocking=non_blocking))

    def pin_memory(self) -> PoseBatch:
        """Called by the DataLoader's pin-memory thread."""
        return self._map(lambda x: x.pin_memory())
