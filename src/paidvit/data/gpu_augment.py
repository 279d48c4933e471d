"""Photometric augmentation and FPM as batched torch operations on the training device.

With ``data.augment_device`` resolving to the training device, a DataLoader worker only
decodes, warps and *draws* each view's augmentation
(:func:`~paidvit.data.photometric.draw_view_augment`, from the sample's own random
streams, exactly as the numpy path draws it); it ships the warped uint8 pixels and the
draw, packed by :func:`pack_view_augment`, and the illumination targets. After the batch
is moved to the device, :func:`augment_images` applies the draws of the whole batch at
once, transform by transform on the views where it fires, in the numpy path's order:
FPM, brightness, contrast, gamma, flare, erase, blur, motion blur, Gaussian noise, ISO
noise, JPEG.

Same transforms and parameters as :mod:`paidvit.data.photometric`, to 1e-5 in intensity
(float rounding; tested, ``tests/data/test_gpu_augment.py``), JPEG bit-identical
(:mod:`paidvit.data.torch_jpeg`). The one difference by design is the noise fields,
drawn by a torch generator seeded with the view's noise seed, so that a view's pixels
depend only on ``(seed, epoch, index)`` on a given device type, whatever the batch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields, replace

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from .batch import PendingAugment, PoseBatch, PoseView
from .fpm import low_frequency_window
from .photometric import IDENTITY_PARAM, ORDER, ViewAugment
from .torch_jpeg import jpeg_roundtrip

STRENGTHS: tuple[str, ...] = ("fpm", *ORDER)
SLOTS: tuple[str, ...] = (
    *STRENGTHS, "flare_cx", "flare_cy", "flare_radius", "flare_angle",
    "erase_y0", "erase_y1", "erase_x0", "erase_x1", "erase_grey",
)  # fmt: skip
"""Columns of a packed draw ``params (P,)``; a strength equal to its identity = not applied."""
SLOT = {name: i for i, name in enumerate(SLOTS)}
NOISE_TRANSFORMS: tuple[str, ...] = ("gauss_noise", "iso_noise")
"""The columns of ``noise_seeds (2,)``."""

NoiseFn = Callable[[int, tuple[int, int], torch.device], Tensor]


def motion_kernel_size(*highs: float) -> int:
    """Side of the packed motion kernels: the longest odd length the ranges can draw (≥ 1)."""
    return max([1, *(2 * round((h - 1) / 2) + 1 for h in highs)])


def pack_view_augment(aug: ViewAugment, kernel_size: int) -> dict[str, np.ndarray]:
    """A view's draw as arrays: ``params (P,)`` float64 in :data:`SLOTS` order,
    ``noise_seeds (2,)`` int64 and ``motion_kernel (k, k)`` float32 (the drawn kernel
    centred, zeros around it; all zeros when motion blur does not fire)."""
    params = [aug.applied.get(name, IDENTITY_PARAM[name]) for name in STRENGTHS]
    params += list(aug.flare or (0.0, 0.0, 1.0, 0.0)) + list(aug.erase or (0, 0, 0, 0, 0.0))
    seeds = [aug.noise_seeds.get(name, 0) for name in NOISE_TRANSFORMS]
    kernel = np.zeros((kernel_size, kernel_size), dtype=np.float32)
    if aug.motion_kernel is not None:
        o = (kernel_size - len(aug.motion_kernel)) // 2
        kernel[o : kernel_size - o, o : kernel_size - o] = aug.motion_kernel
    return {"params": np.asarray(params, dtype=np.float64),
            "noise_seeds": np.asarray(seeds, dtype=np.int64), "motion_kernel": kernel}  # fmt: skip


def torch_noise_field(seed: int, shape: tuple[int, int], device: torch.device) -> Tensor:
    """The standard normal field ``shape`` float32 of a noise seed, on ``device``."""
    generator = torch.Generator(device=device).manual_seed(seed)
    return torch.randn(shape, generator=generator, device=device)


# --- the transforms: (x (n, H, W) float32, params (n, P), extra) → x (n, H, W) --------


def _col(p: Tensor, name: str) -> Tensor:
    return p[:, SLOT[name], None, None].to(torch.float32)  # (n, 1, 1)


def _brightness(x: Tensor, p: Tensor, extra: Tensor | None) -> Tensor:
    return x + _col(p, "brightness")


def _contrast(x: Tensor, p: Tensor, extra: Tensor | None) -> Tensor:
    mean = x.mean(dim=(-2, -1), keepdim=True)
    return (x - mean) * _col(p, "contrast") + mean


def _gamma(x: Tensor, p: Tensor, extra: Tensor | None) -> Tensor:
    return x.clamp(0.0, 1.0).pow(_col(p, "gamma"))


def _flare(x: Tensor, p: Tensor, extra: Tensor | None) -> Tensor:
    """A round glow of height ``peak`` and a thin glare streak (see the numpy path)."""
    h, w = x.shape[-2:]
    dy = torch.arange(h, dtype=torch.float32, device=x.device)[:, None] - _col(p, "flare_cy")
    dx = torch.arange(w, dtype=torch.float32, device=x.device)[None, :] - _col(p, "flare_cx")
    radius, angle = p[:, SLOT["flare_radius"]], p[:, SLOT["flare_angle"]]
    two_r2 = (2 * radius * radius).to(torch.float32)[:, None, None]
    cos, sin = (f(angle).to(torch.float32)[:, None, None] for f in (torch.cos, torch.sin))
    glow = torch.exp(-(dx * dx + dy * dy) / two_r2)  # (n, H, W)
    along, across = dx * cos + dy * sin, dy * cos - dx * sin
    length = (4 * radius).to(torch.float32)[:, None, None]
    width = (0.1 * radius).to(torch.float32)[:, None, None]
    streak = torch.exp(-((along / length) ** 2) - (across / width) ** 2)
    return x + _col(p, "flare") * (glow + 0.5 * streak)


def _erase(x: Tensor, p: Tensor, extra: Tensor | None) -> Tensor:
    h, w = x.shape[-2:]
    rows = torch.arange(h, device=x.device)[:, None]
    cols = torch.arange(w, device=x.device)[None, :]
    y0, y1, x0, x1 = (p[:, SLOT[f"erase_{k}"], None, None] for k in ("y0", "y1", "x0", "x1"))
    inside = (rows >= y0) & (rows < y1) & (cols >= x0) & (cols < x1)  # (n, H, W)
    return torch.where(inside, _col(p, "erase_grey"), x)


def _reflect_index(n: int, pad: int, device: torch.device) -> Tensor:
    """Indices of OpenCV's ``BORDER_REFLECT`` padding (``fedcba|abcdefgh|hgfedcb``)."""
    m = torch.arange(-pad, n + pad, device=device) % (2 * n)
    return torch.where(m < n, m, 2 * n - 1 - m)


def _correlate(x: Tensor, kernels: Tensor) -> Tensor:
    """Each image ``(n, H, W)`` correlated with its kernel ``(n, kh, kw)`` (odd sides), with
    ``BORDER_REFLECT`` borders; same size out."""
    n, h, w = x.shape
    kh, kw = kernels.shape[-2:]
    rows = _reflect_index(h, kh // 2, x.device)
    cols = _reflect_index(w, kw // 2, x.device)
    padded = x[:, rows][:, :, cols]  # (n, H + kh - 1, W + kw - 1)
    out = F.conv2d(padded[None], kernels[:, None].to(x.dtype), groups=n)  # (1, n, H, W)
    return out[0]


def gaussian_kernels(sigma: Tensor) -> Tensor:
    """OpenCV's float Gaussian kernels ``(n, k)`` for stds ``(n,)``, zero-padded to the
    longest: own length ``round(8σ + 1) | 1``, weights ``exp(−x²/2σ²)`` normalised."""
    sizes = [int(round(8 * float(s) + 1)) | 1 for s in sigma.tolist()]
    k = max(sizes)
    x = torch.arange(k, dtype=torch.float64, device=sigma.device) - (k - 1) / 2  # (k,)
    half = torch.tensor(sizes, device=sigma.device)[:, None] // 2
    s = sigma.to(torch.float64)[:, None]
    weights = torch.exp(-(x * x) / (2 * s * s)) * (x.abs() <= half)
    return (weights / weights.sum(-1, keepdim=True)).to(torch.float32)


def _blur(x: Tensor, p: Tensor, extra: Tensor | None) -> Tensor:
    kernels = gaussian_kernels(p[:, SLOT["blur"]])  # (n, k)
    return _correlate(_correlate(x, kernels[:, None, :]), kernels[:, :, None])


def _motion_blur(x: Tensor, p: Tensor, extra: Tensor | None) -> Tensor:
    return _correlate(x, extra)


def _gauss_noise(x: Tensor, p: Tensor, extra: Tensor | None) -> Tensor:
    return x + _col(p, "gauss_noise") * extra


def _iso_noise(x: Tensor, p: Tensor, extra: Tensor | None) -> Tensor:
    a = _col(p, "iso_noise")
    return x + (x.clamp(0.0, 1.0).sqrt() * (0.08 * a) + 0.02 * a) * extra


def _jpeg(x: Tensor, p: Tensor, extra: Tensor | None) -> Tensor:
    levels = torch.floor(x.clamp(0.0, 1.0) * 255.0 + 0.5)
    return jpeg_roundtrip(levels, p[:, SLOT["jpeg"]]) / 255.0


_OPS: dict[str, Callable[[Tensor, Tensor, Tensor | None], Tensor]] = {
    "brightness": _brightness, "contrast": _contrast, "gamma": _gamma, "flare": _flare,
    "erase": _erase, "blur": _blur, "motion_blur": _motion_blur, "gauss_noise": _gauss_noise,
    "iso_noise": _iso_noise, "jpeg": _jpeg,
}  # fmt: skip


def fourier_amplitude_mix_batch(x: Tensor, partner: Tensor, lam: Tensor, window: float) -> Tensor:
    """Batched :func:`~paidvit.data.fpm.fourier_amplitude_mix`.

    Args:
        x: ``(n, H, W)`` float32 in [0, 1]. partner: ``(n, H, W)`` uint8, already at the
            crop size (:func:`~paidvit.data.fpm.partner_pixels`). lam: ``(n,)`` weights.
    Returns:
        ``(n, H, W)`` float32 clipped to [0, 1].
    """
    h, w = x.shape[-2:]
    spec = torch.fft.rfft2(x)
    amp_other = torch.fft.rfft2(partner.to(torch.float32) / 255.0).abs()
    rows, cols = (torch.from_numpy(i).to(x.device) for i in low_frequency_window((h, w), window))
    block = spec[:, rows[:, None], cols]  # (n, r, c)
    amp = block.abs()
    lam = lam.to(torch.float32)[:, None, None]
    mixed = (1.0 - lam) * amp + lam * amp_other[:, rows[:, None], cols]
    phase = torch.where(amp > 1e-12, block / amp.clamp_min(1e-12), torch.ones_like(block))
    spec[:, rows[:, None], cols] = mixed * phase
    return torch.fft.irfft2(spec, s=(h, w)).clamp(0.0, 1.0)


def augment_images(
    pixels: Tensor, pending: PendingAugment, fpm_window: float, noise: NoiseFn = torch_noise_field
) -> Tensor:
    """Apply a batch's drawn augmentation.

    Args:
        pixels: ``(B, H, W)`` uint8 (or float grey levels) warped crops, on the device.
        pending: the draws; ``motion_kernel`` and ``partner`` on the device.
        fpm_window: ``augment.fpm.window``.
        noise: ``(seed, shape, device) → (H, W)`` standard normal field.
    Returns:
        ``(B, H, W)`` float32 in [0, 1].
    """
    device = pixels.device
    x = pixels.to(torch.float32) / 255.0
    params = pending.params.to(device, non_blocking=True)
    for name in STRENGTHS:
        fired = torch.nonzero(pending.params[:, SLOT[name]] != IDENTITY_PARAM[name])[:, 0]
        if fired.numel() == 0:
            continue
        rows = fired.to(device, non_blocking=True)
        p = params[rows]
        if name == "fpm":
            x[rows] = fourier_amplitude_mix_batch(
                x[rows], pending.partner[rows], p[:, SLOT["fpm"]], fpm_window
            )
            continue
        extra = None
        if name in NOISE_TRANSFORMS:
            seeds = pending.noise_seeds[fired, NOISE_TRANSFORMS.index(name)].tolist()
            extra = torch.stack([noise(s, tuple(x.shape[-2:]), device) for s in seeds])
        elif name == "motion_blur":
            extra = pending.motion_kernel[rows]
        x[rows] = _OPS[name](x[rows], p, extra)
    return x.clamp_(0.0, 1.0)


def normalise(x: Tensor, mean: Tensor, std: Tensor) -> Tensor:
    """``(B, H, W)`` in [0, 1] → ``(B, 3, H, W)`` three identical channels, normalised."""
    return (x[:, None] - mean.view(1, 3, 1, 1)) / std.view(1, 3, 1, 1)


PoseTargets = Callable[[Tensor, Tensor, Tensor], dict[str, Tensor]]
"""``(crop (B, 3), R_cam_obj (B, 3, 3), t_cam_obj (B, 3))`` float64 → ``U``, ``r6d``,
``keypoints`` float32 (:meth:`paidvit.data.PoseDataset.pose_targets`)."""


class DeviceAugment:
    """Completes the pending views of a batch already on the device: the augmentation and
    normalisation of ``image``, and the pose targets.

    Args:
        mean, std: the backbone's normalisation (3 values each).
        fpm_window: ``augment.fpm.window``.
        pose_targets: computes ``U``, ``r6d`` and ``keypoints`` from the views' ``pose``.
    """

    def __init__(
        self,
        mean: tuple[float, ...],
        std: tuple[float, ...],
        fpm_window: float,
        pose_targets: PoseTargets | None = None,
    ) -> None:
        self.mean = torch.tensor(mean, dtype=torch.float32)
        self.std = torch.tensor(std, dtype=torch.float32)
        self.fpm_window, self.pose_targets = fpm_window, pose_targets

    def view(self, view: PoseView) -> PoseView:
        """The view with ``image`` augmented and normalised ``(B, 3, H, W)``, its pose
        targets computed, nothing pending."""
        pending = view.pending
        if pending is None:
            return view
        device = view.image.device
        x = augment_images(view.image[:, 0], pending, self.fpm_window)
        done = {"image": normalise(x, self.mean.to(device), self.std.to(device))}
        if pending.pose is not None and self.pose_targets is not None:
            B = pending.pose.shape[0]
            crop, R, t = pending.pose.split((3, 9, 3), dim=-1)
            done.update(self.pose_targets(crop, R.reshape(B, 3, 3), t))
        return replace(view, **done, pending=None)

    def __call__(self, batch: PoseBatch) -> PoseBatch:
        views = {f.name: getattr(batch, f.name) for f in fields(batch)}
        done = {k: self.view(v) for k, v in views.items() if isinstance(v, PoseView)}
        return replace(batch, **done)
