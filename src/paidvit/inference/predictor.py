"""The Python API: a camera-frame pose, with uncertainty, from one raw image.

::

    predictor = Predictor.from_checkpoint("run/checkpoints/best.pt", device="cpu")
    result = predictor.predict("img000001.jpg", camera="speedplusv2/camera.json")
    result.q_wxyz, result.t_cam_obj, result.sigma, result.box, result.timings_ms

Without a box the target is found by the model's mask head (pass 1 on the whole image,
:mod:`paidvit.inference.localization`); a given box skips pass 1. Pass 2 runs the model on
the test crop ``crop_from_box(box, data.pad)`` and recovers ``(R_cam_obj, t_cam_obj)``
with the model's own parameter-free recovery, in float64.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from ..constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS, SPEEDPLUS_IMAGE_SIZE
from ..data.speedplus import Camera, read_camera
from ..errors import UserError
from ..eval.predictions import POSE_OUTPUT_NAMES  # the 9 outputs' names, keys of ``sigma``
from ..geometry import crop_from_box, rotmat_to_quat
from .images import InputSpec, make_inputs, read_image, to_gray_float
from .localization import MASK_THRESHOLD, localize
from .timing import StageTimer
from .tta import RotationEnsemble, check_tta

SIGMA_FD_STEP = 1e-5
"""Central-difference step in U for the propagation of σ to ``t_cam_obj``."""

ImageLike = str | Path | np.ndarray
CameraLike = Camera | str | Path | None


@dataclass
class PoseResult:
    """The pose of the target in one image.

    Attributes:
        q_wxyz: ``(4,)`` scalar-first unit quaternion of ``R_cam_obj`` (w ≥ 0).
        R_cam_obj: ``(3, 3)``; t_cam_obj: ``(3,)`` metres — ``x_cam = R x_obj + t``.
        box: ``(4,)`` ``(x1, y1, x2, y2)`` full-image pixels of the target box used.
        box_source: ``"mask"`` (found by pass 1) or ``"user"`` (given).
        crop: ``(3,)`` ``(crop_cx, crop_cy, s)`` of pass 2, full-image pixels.
        sigma: σ = exp(½ log σ²) of each of the 9 pose outputs (keys
            :data:`POSE_OUTPUT_NAMES`; ``Ux, Uy`` in crop sides, ``Uz`` in log-depth), or
            None when the model has no NLL head.
        sigma_t_cam_obj_m: ``(3,)`` first-order σ of ``t_cam_obj`` in metres propagated
            from the σ of ``(Ux, Uy, Uz)`` through the recovery, or None.
        image_size: (W, H) pixels. timings_ms: stage name → milliseconds.
        tta: K of the rotation ensemble the pose comes from (1: none).
    """

    q_wxyz: np.ndarray
    R_cam_obj: np.ndarray
    t_cam_obj: np.ndarray
    box: np.ndarray
    box_source: str
    crop: np.ndarray
    sigma: dict[str, float] | None
    sigma_t_cam_obj_m: np.ndarray | None
    image_size: tuple[int, int]
    timings_ms: dict[str, float] = field(default_factory=dict)
    tta: int = 1

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready plain values (lists and floats)."""
        sig_t = self.sigma_t_cam_obj_m
        return {
            "q_wxyz": self.q_wxyz.tolist(),
            "t_cam_obj_m": self.t_cam_obj.tolist(),
            "R_cam_obj": self.R_cam_obj.tolist(),
            "sigma": self.sigma,
            "sigma_t_cam_obj_m": None if sig_t is None else sig_t.tolist(),
            "box": self.box.tolist(),
            "box_source": self.box_source,
            "crop": self.crop.tolist(),
            "image_size": list(self.image_size),
            "tta": self.tta,
            "timings_ms": self.timings_ms,
        }


def default_camera() -> Camera:
    """The SPEED+ camera (``paidvit.constants``): 1920×1200 with its lens distortion."""
    return Camera(
        K=torch.tensor(SPEEDPLUS_CAMERA_MATRIX, dtype=torch.float64),
        dist=torch.tensor(SPEEDPLUS_DIST_COEFFS, dtype=torch.float64),
        image_size=SPEEDPLUS_IMAGE_SIZE,
    )


def resolve_camera(camera: CameraLike, image_size: tuple[int, int], source: str) -> Camera:
    """The camera of an image of ``image_size`` (W, H): given, read from a file, or SPEED+'s.

    Raises:
        UserError: when the file is missing/malformed, or its size is not the image's.
    """
    if camera is None:
        cam, what = default_camera(), "the default SPEED+ camera"
    elif isinstance(camera, Camera):
        cam, what = camera, "the given camera"
    else:
        cam, what = read_camera(camera), f"camera {camera}"
    if tuple(cam.image_size) != tuple(image_size):
        (w, h), (nu, nv) = image_size, cam.image_size
        raise UserError(
            f"{source}: the image is {w}x{h} but {what} is for {nu}x{nv} images; "
            "give the camera.json of these images with --camera"
        )
    return cam


def validate_box(bbox: Sequence[float], image_size: tuple[int, int], source: str) -> Tensor:
    """A user box ``(x1, y1, x2, y2)`` → ``(4,)`` float64, checked against the image.

    Raises:
        UserError: unless it has 4 finite numbers with x1 < x2, y1 < y2, and lies inside
            the image ``[-0.5, W - 0.5] × [-0.5, H - 0.5]`` (pixel-centre convention).
    """
    box = torch.as_tensor(np.asarray(bbox, dtype=np.float64).reshape(-1))
    if box.numel() != 4 or not torch.isfinite(box).all():
        raise UserError(f"{source}: a box is 4 finite numbers x1,y1,x2,y2, got {list(bbox)}")
    x1, y1, x2, y2 = box.tolist()
    if not (x1 < x2 and y1 < y2):
        raise UserError(f"{source}: box {x1:g},{y1:g},{x2:g},{y2:g} needs x1 < x2 and y1 < y2")
    w, h = image_size
    if x1 < -0.5 or y1 < -0.5 or x2 > w - 0.5 or y2 > h - 0.5:
        raise UserError(
            f"{source}: box {x1:g},{y1:g},{x2:g},{y2:g} lies outside the {w}x{h} image "
            f"(x in [-0.5, {w - 0.5:g}], y in [-0.5, {h - 0.5:g}])"
        )
    return box


@dataclass
class PoseEstimates:
    """Pass-2 results for B images, float64 on the CPU.

    Attributes:
        R_cam_obj: ``(B, 3, 3)``; t_cam_obj: ``(B, 3)`` metres.
        pose: ``(B, 9)`` the pose-head output ``[Ux, Uy, Uz, r6d]``.
        pose_logvar: ``(B, 9)`` its log-variances, or None without NLL.
        boxes: ``(B, 4)`` the boxes; crops: ``(B, 3)`` ``crop_from_box(boxes, pad)``.
    """

    R_cam_obj: Tensor
    t_cam_obj: Tensor
    pose: Tensor
    pose_logvar: Tensor | None
    boxes: Tensor
    crops: Tensor


@torch.no_grad()
def estimate_poses(
    model: nn.Module,
    images: Sequence[np.ndarray],
    boxes: Tensor,
    K: Tensor,
    dist: Tensor | None,
    spec: InputSpec,
    *,
    pad: float = 1.2,
    timer: StageTimer | None = None,
    tta: int = 1,
) -> PoseEstimates:
    """Pass 2 for a batch: poses of the targets in B grey images ``(H, W)`` from their boxes.

    Args:
        model: a :class:`~paidvit.models.PaidViT` (or its interface) in eval mode.
        boxes: ``(B, 4)`` full-image pixels; the crops are ``crop_from_box(boxes, pad)``.
        K: ``(B or 1, 3, 3)``; dist: ``(B or 1, 5)`` or None — the images' camera.
        timer: optional; records ``pass2`` (crop + forward) and ``recovery``.
        tta: K of the rotation ensemble (:mod:`paidvit.inference.tta`): the K turned
            crops of every image go through one forward; 1 is the plain path.
    """
    timer = timer or StageTimer(next(model.parameters()).device)
    boxes = boxes.detach().to("cpu", torch.float64)
    crops = crop_from_box(boxes, pad)  # (B, 3)
    ensemble = None if tta == 1 else RotationEnsemble.for_normalisation(tta, spec.mean, spec.std)
    with timer("pass2"):
        x = make_inputs(images, crops, spec).to(next(model.parameters()).device)
        out = model(x if ensemble is None else ensemble.inputs(x), with_mask=False, with_aux=False)
    with timer("recovery"):
        pose = out.pose.detach().to("cpu", torch.float64)  # (B, 9) or (B·K, 9)
        logvar = out.pose_logvar
        logvar = None if logvar is None else logvar.detach().to("cpu", torch.float64)
        B = crops.shape[0]
        K64 = K.to(torch.float64).expand(B, 3, 3)
        dist64 = None if dist is None else dist.to(torch.float64).expand(B, 5)
        if ensemble is None:
            R, t = model.recover(pose, K64, dist64, crops)
        else:
            combined = ensemble.combine(model, pose, logvar, K64, dist64, crops)
            R, t, pose, logvar = (combined.R_cam_obj, combined.t_cam_obj, combined.pose,
                                  combined.pose_logvar)  # fmt: skip
    return PoseEstimates(
        R_cam_obj=R, t_cam_obj=t, pose=pose, pose_logvar=logvar, boxes=boxes, crops=crops
    )


class Predictor:
    """Pose from raw images with a trained PAID-ViT (any module with its interface).

    Args:
        model: a :class:`~paidvit.models.PaidViT` (put in eval mode here).
        spec: its input size and normalisation (:meth:`InputSpec.from_model_config`).
        pad: crop side / box side of pass 2 (the config's ``data.pad``, 1.2).
        mask_threshold: probability threshold of the pass-1 mask.
        tta: K of the test-time rotation ensemble of pass 2 (:mod:`paidvit.inference.tta`;
            1 = none, the default).
        refine: refinement steps of the localisation without a box (:func:`localize`;
            the checkpoint's ``eval.localize_refine``).
    """

    def __init__(
        self,
        model: nn.Module,
        spec: InputSpec,
        *,
        pad: float = 1.2,
        mask_threshold: float = MASK_THRESHOLD,
        tta: int = 1,
        refine: int = 0,
    ) -> None:
        self.model = model.eval()
        self.refine = refine
        self.spec = spec
        self.pad = pad
        self.mask_threshold = mask_threshold
        self.tta = check_tta(tta, "tta")
        self.device = next(model.parameters()).device

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        device: str | torch.device = "cpu",
        *,
        use_ema: bool = True,
        tta: int | None = None,
    ) -> Predictor:
        """Load a training checkpoint (EMA weights by default) onto ``device``.

        ``tta``: K of the rotation ensemble (default: the checkpoint's ``eval.tta``, 1).

        Raises:
            UserError: for a missing file, a non-paidvit file or an incompatible version.
        """
        from ..train.checkpoint import load_model_from_checkpoint

        model, cfg, _ = load_model_from_checkpoint(path, use_ema=use_ema, device=device)
        k = cfg.eval.tta if tta is None else tta
        return cls(model, InputSpec.from_model_config(cfg.model), pad=cfg.data.pad, tta=k,
                   refine=cfg.eval.localize_refine)  # fmt: skip

    @torch.no_grad()
    def predict(
        self,
        image: ImageLike,
        camera: CameraLike = None,
        bbox: Sequence[float] | None = None,
        *,
        name: str | None = None,
    ) -> PoseResult:
        """The pose of the target in ``image``.

        Args:
            image: a file path (8/16-bit, grey/RGB) or an array ``(H, W[, 3])`` (uint8,
                uint16, or float in [0, 1]; colour arrays in RGB order).
            camera: a :class:`~paidvit.data.Camera`, a ``camera.json`` path, or None for
                the SPEED+ camera; its size must be the image's.
            bbox: ``(x1, y1, x2, y2)`` full-image pixels; None = find it (pass 1).
            name: how messages name the image (default: its path, or "image").
        """
        timer = StageTimer(self.device)
        with timer("decode"):
            if isinstance(image, np.ndarray):
                gray, source = to_gray_float(image), name or "image"
            else:
                gray, source = read_image(image), name or str(image)
        size = (int(gray.shape[1]), int(gray.shape[0]))
        cam = resolve_camera(camera, size, source)
        if bbox is None:
            loc = localize(self.model, [gray], self.spec, threshold=self.mask_threshold,
                           timer=timer, refine=self.refine, camera=cam, pad=self.pad)  # fmt: skip
            if not bool(loc.found[0]):
                raise UserError(
                    f"{source}: the mask head found no target (no pixel above "
                    f"{self.mask_threshold:g}); give the box with --bbox x1,y1,x2,y2"
                )
            box, box_source = loc.boxes[0], "mask"
        else:
            box, box_source = validate_box(bbox, size, source), "user"
        K, dist = cam.K[None], cam.dist[None]  # (1, 3, 3), (1, 5)
        est = estimate_poses(self.model, [gray], box[None], K, dist, self.spec, pad=self.pad,
                             timer=timer, tta=self.tta)  # fmt: skip
        with timer("recovery"):
            result = self._result(est, K, dist, box_source, size)
        result.timings_ms = {**timer.ms, "total": timer.total_ms}
        return result

    def _result(
        self, est: PoseEstimates, K: Tensor, dist: Tensor, box_source: str, size: tuple[int, int]
    ) -> PoseResult:
        """The first pose of ``est`` as a :class:`PoseResult`, with σ when the model has NLL."""
        sigma = sigma_t = None
        if est.pose_logvar is not None:
            std = torch.exp(0.5 * est.pose_logvar[0])  # (9,)
            sigma = dict(zip(POSE_OUTPUT_NAMES, std.tolist(), strict=True))
            sigma_t = self._translation_sigma(est.pose[:1], std[:3], K, dist, est.crops[:1])
        return PoseResult(
            q_wxyz=rotmat_to_quat(est.R_cam_obj[0]).numpy(),
            R_cam_obj=est.R_cam_obj[0].numpy(),
            t_cam_obj=est.t_cam_obj[0].numpy(),
            box=est.boxes[0].numpy(),
            box_source=box_source,
            crop=est.crops[0].numpy(),
            sigma=sigma,
            sigma_t_cam_obj_m=sigma_t,
            image_size=size,
            tta=self.tta,
        )

    def _translation_sigma(
        self, pose: Tensor, std_U: Tensor, K: Tensor, dist: Tensor, crop: Tensor
    ) -> np.ndarray:
        """First-order σ ``(3,)`` of t: ``sqrt(diag(J diag(σ_U²) Jᵀ))``, J = ∂t/∂U ``(3, 3)``.

        J by central differences in float64 (step :data:`SIGMA_FD_STEP`), the six
        perturbed poses recovered in one batch: as accurate as autograd here (error
        ~1e-10 relative) at a fifth of its cost.
        """
        steps = SIGMA_FD_STEP * torch.cat((torch.eye(3), -torch.eye(3))).to(pose)  # (6, 3)
        probes = pose.expand(6, -1).clone()  # (6, 9)
        probes[:, :3] += steps
        n = probes.shape[0]
        _, t = self.model.recover(probes, K.expand(n, 3, 3), dist.expand(n, 5), crop.expand(n, 3))
        J = (t[:3] - t[3:]).T / (2 * SIGMA_FD_STEP)  # (3, 3): J[i, k] = ∂t_i/∂U_k
        return torch.sqrt(((J * std_U) ** 2).sum(-1)).numpy()
