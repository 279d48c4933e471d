"""Report figures (matplotlib, no pyplot state): pose overlays, error plots, token maps.

Every function returns a :class:`matplotlib.figure.Figure`; :func:`save_png` writes and
closes it. Overlays draw the ground truth solid and the prediction dashed: the projected
Tango wireframe (:data:`paidvit.constants.TANGO_WIREFRAME_EDGES`) and the body axes, both
through :func:`paidvit.geometry.project_points` with the image's K and distortion.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import NullFormatter

from ..constants import TANGO_KEYPOINTS_M, TANGO_WIREFRAME_EDGES
from ..files import atomic_output
from ..geometry import box_from_points, crop_from_box, project_points
from .predictions import POSE_OUTPUT_NAMES, DomainPredictions

AXIS_LENGTH_M = 0.5
"""Length of the drawn body axes, metres *(choice: about the size of Tango)*."""
AXIS_COLOURS = ("#ff3b30", "#34c759", "#0a84ff")
GT_COLOUR, PRED_COLOUR = "#00e5ff", "#ff9f0a"
_DOMAIN_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")


@dataclass
class PoseOverlay:
    """One image with its label and predicted pose, for :func:`overlay_figure`.

    Attributes:
        image: ``(H, W)`` uint8 full grayscale image.
        K: ``(3, 3)``; dist: ``(5,)`` — the camera.
        R_gt, R_pred: ``(3, 3)`` ``R_cam_obj``; t_gt, t_pred: ``(3,)`` metres.
        title: text above the image (e.g. ``"lightbox · worst · img000042.jpg"``).
        E_R_deg, E_t_m: the errors written on the overlay.
    """

    image: np.ndarray
    K: np.ndarray
    dist: np.ndarray
    R_gt: np.ndarray
    t_gt: np.ndarray
    R_pred: np.ndarray
    t_pred: np.ndarray
    title: str
    E_R_deg: float
    E_t_m: float


DISPLAY_PERCENTILE = 99.5
"""Grey images are shown from black to this percentile (dark space images stay readable)."""


def display_max(image: np.ndarray, full_scale: float) -> float:
    """Upper display limit: :data:`DISPLAY_PERCENTILE` of ``image``, at least 5 % of full scale."""
    return max(float(np.percentile(image, DISPLAY_PERCENTILE)), 0.05 * full_scale)


def project_body_points(
    points_obj: np.ndarray,
    R_cam_obj: np.ndarray,
    t_cam_obj: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
) -> np.ndarray:
    """Body-frame points ``(P, 3)`` m → distorted pixels ``(P, 2)`` (float64 numpy)."""
    x_obj = torch.as_tensor(points_obj, dtype=torch.float64)
    R = torch.as_tensor(R_cam_obj, dtype=torch.float64)
    x_cam = x_obj @ R.T + torch.as_tensor(t_cam_obj, dtype=torch.float64)  # (P, 3)
    K_t = torch.as_tensor(K, dtype=torch.float64)
    dist_t = torch.as_tensor(dist, dtype=torch.float64)
    return project_points(x_cam, K_t, dist_t).numpy()


def _overlay_points(R: np.ndarray, t: np.ndarray, K: np.ndarray, dist: np.ndarray):
    keypoints = np.asarray(TANGO_KEYPOINTS_M)
    axes = np.vstack([np.zeros(3), AXIS_LENGTH_M * np.eye(3)])  # origin, x, y, z tips
    return project_body_points(keypoints, R, t, K, dist), project_body_points(axes, R, t, K, dist)


def _view_window(points: np.ndarray, size: tuple[int, int], pad: float) -> tuple[float, ...]:
    """Square window ``(x0, x1, y0, y1)`` around pixels ``(P, 2)``, pad × their box side."""
    box = box_from_points(torch.as_tensor(points), image_size=size)
    cx, cy, s = crop_from_box(box, pad).tolist()
    s = max(s, 32.0)
    return cx - s / 2, cx + s / 2, cy + s / 2, cy - s / 2


def _draw_pose(ax: Axes, keypoints_uv: np.ndarray, axes_uv: np.ndarray, linestyle: str,
               colour: str) -> None:  # fmt: skip
    """Wireframe edges, antenna tips (circles) and body axes of one pose."""
    for i, j in TANGO_WIREFRAME_EDGES:
        ax.plot(*keypoints_uv[[i, j]].T, linestyle=linestyle, color=colour, lw=1.4)
    ax.plot(*keypoints_uv[8:].T, "o", color=colour, ms=3, mfc="none")
    for k in range(3):
        ax.plot(*axes_uv[[0, k + 1]].T, linestyle=linestyle, color=AXIS_COLOURS[k], lw=2.0)


def overlay_figure(case: PoseOverlay, pad: float = 1.6) -> Figure:
    """Zoom on the target; wireframe and axes of the label (solid) and the prediction (dashed)."""
    fig = Figure(figsize=(4.2, 4.4), dpi=100)
    ax = fig.add_subplot(facecolor="black")  # outside the image reads as black, as in a crop
    ax.imshow(case.image, cmap="gray", vmin=0, vmax=display_max(case.image, 255.0),
              interpolation="bilinear")  # fmt: skip
    kp_gt, ax_gt = _overlay_points(case.R_gt, case.t_gt, case.K, case.dist)
    kp_pr, ax_pr = _overlay_points(case.R_pred, case.t_pred, case.K, case.dist)
    _draw_pose(ax, kp_gt, ax_gt, "-", GT_COLOUR)
    _draw_pose(ax, kp_pr, ax_pr, "--", PRED_COLOUR)
    h, w = case.image.shape[:2]
    x0, x1, y0, y1 = _view_window(np.vstack([kp_gt, ax_gt, kp_pr]), (w, h), pad)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.text(
        0.02,
        0.02,
        f"E_R = {case.E_R_deg:.2f}°\nE_t = {case.E_t_m:.3f} m",
        transform=ax.transAxes,
        color="white",
        fontsize=9,
        va="bottom",
        bbox=dict(facecolor="black", alpha=0.6, lw=0),
    )
    handles = [Line2D([], [], color=GT_COLOUR, ls="-", label="ground truth"),
               Line2D([], [], color=PRED_COLOUR, ls="--", label="prediction")]  # fmt: skip
    ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.6)
    ax.set_title(case.title, fontsize=9, parse_math=False)  # a file name may hold '$'
    ax.set_xticks([])
    ax.set_yticks([])  # no set_axis_off: it would hide the black background too
    fig.tight_layout()
    return fig


_ERRORS: tuple[tuple[str, str, str], ...] = (
    ("E_R_deg", "E_R (°)", "rotation error"),
    ("E_t_m", "E_t (m)", "translation error"),
)
"""(PoseScores field, axis label, title) of the two panels of every error figure."""
ErrorPlot = Callable[[Axes, DomainPredictions, np.ndarray, str], None]


def _error_figure(
    predictions: Sequence[DomainPredictions], plot: ErrorPlot, xlabel: str | None,
    ylabel: str | None, title: str,
) -> Figure:  # fmt: skip
    """Rotation (left) and translation (right) panels; ``plot(ax, pred, errors, colour)``
    draws one domain; a label None is the error's own label."""
    fig = Figure(figsize=(9, 3.4), dpi=100)
    axes = fig.subplots(1, 2)
    for i, pred in enumerate(predictions):
        scores = pred.scores()
        colour = _DOMAIN_COLOURS[i % len(_DOMAIN_COLOURS)]
        for ax, (field, _, _) in zip(axes, _ERRORS, strict=True):
            plot(ax, pred, getattr(scores, field), colour)
    for ax, (_, label, name) in zip(axes, _ERRORS, strict=True):
        ax.set(xlabel=xlabel or label, ylabel=ylabel or label, title=f"{name}{title}")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def error_histograms(predictions: Sequence[DomainPredictions], bins: int = 40) -> Figure:
    """Histograms of E_R (°) and E_t (m), one outline per domain."""

    def plot(ax: Axes, pred: DomainPredictions, errors: np.ndarray, colour: str) -> None:
        ax.hist(errors, bins=bins, histtype="step", color=colour, lw=1.5, label=pred.domain)

    return _error_figure(predictions, plot, None, "images", "")


def error_cdfs(predictions: Sequence[DomainPredictions]) -> Figure:
    """Cumulative distributions of E_R (°) and E_t (m), one curve per domain."""

    def plot(ax: Axes, pred: DomainPredictions, errors: np.ndarray, colour: str) -> None:
        fraction = np.arange(1, len(errors) + 1) / max(len(errors), 1)
        ax.plot(np.sort(errors), fraction, color=colour, label=pred.domain)
        ax.set_ylim(0, 1.01)

    return _error_figure(predictions, plot, None, "fraction of images ≤ x", " CDF")


def error_vs_distance(predictions: Sequence[DomainPredictions]) -> Figure:
    """E_R (°) and E_t (m) against the true distance ‖t‖ (m), one colour per domain."""

    def plot(ax: Axes, pred: DomainPredictions, errors: np.ndarray, colour: str) -> None:
        ax.scatter(pred.distance_m(), errors, s=8, alpha=0.6, color=colour, label=pred.domain)

    return _error_figure(predictions, plot, "distance ‖t‖ (m)", None, " vs distance")


def _binned_rms(sigma: np.ndarray, residual: np.ndarray, bins: int) -> tuple[np.ndarray, ...]:
    """Mean predicted σ and RMS residual in ``bins`` equal-count bins of σ."""
    order = np.argsort(sigma)
    groups = [g for g in np.array_split(order, min(bins, sigma.size)) if g.size]
    mean_sigma = np.array([sigma[g].mean() for g in groups])
    rms = np.array([np.sqrt(np.mean(residual[g] ** 2)) for g in groups])
    return mean_sigma, rms


def calibration_figure(residual: np.ndarray, logvar: np.ndarray, bins: int = 10) -> Figure:
    """Predicted σ = exp(½ log σ²) against the RMS of the actual residual, per output group.

    ``residual`` and ``logvar`` ``(N, 9)`` over the pose-head outputs
    ``[Ux, Uy, Uz, r6d]``; equal-count bins of σ; a calibrated model lies on the diagonal.
    """
    fig = Figure(figsize=(4.6, 4.2), dpi=100)
    ax = fig.add_subplot()
    groups = {"U (Ux, Uy, Uz)": slice(0, 3), "r6d": slice(3, len(POSE_OUTPUT_NAMES))}
    lo, hi = np.inf, 0.0
    for (name, cols), colour in zip(groups.items(), _DOMAIN_COLOURS, strict=False):
        sigma = np.exp(0.5 * logvar[:, cols]).ravel()
        mean_sigma, rms = _binned_rms(sigma, residual[:, cols].ravel(), bins)
        ax.plot(mean_sigma, rms, "o-", color=colour, label=name)
        lo, hi = min(lo, mean_sigma.min(), rms.min()), max(hi, mean_sigma.max(), rms.max())
    lo = max(lo, 1e-6)
    ax.plot([lo, hi], [lo, hi], "k--", lw=1, label="calibrated")
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="predicted σ",
        ylabel="RMS actual error",
        title="σ calibration (pose-head outputs)",
    )
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_minor_formatter(NullFormatter())
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


@dataclass
class TokenMaps:
    """Maps over one input crop, for :func:`token_maps_figure`; absent parts are None.

    Attributes:
        crop: ``(S, S)`` float crop in [0, 1] as the model saw it (un-normalised).
        alpha: ``(gh, gw)`` PAUP attention weights.
        patch_logvar: ``(gh, gw)`` PAUP patch log σ².
        gradcam: ``(S, S)`` Grad-CAM of the pose output, in [0, 1].
        mask_pred: ``(Hm, Wm)`` predicted mask probability; mask_true: ``(Hm, Wm)`` {0, 1}.
    """

    crop: np.ndarray
    alpha: np.ndarray | None = None
    patch_logvar: np.ndarray | None = None
    gradcam: np.ndarray | None = None
    mask_pred: np.ndarray | None = None
    mask_true: np.ndarray | None = None


def _heat_panel(fig, ax, crop, heat, title: str, cmap: str) -> None:
    S = crop.shape[0]
    vmax = display_max(crop, 1.0)
    ax.imshow(crop, cmap="gray", vmin=0, vmax=vmax, extent=(-0.5, S - 0.5, S - 0.5, -0.5))
    im = ax.imshow(
        heat, cmap=cmap, alpha=0.55, extent=(-0.5, S - 0.5, S - 0.5, -0.5), interpolation="nearest"
    )
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
    ax.set_title(title, fontsize=9)


def token_maps_figure(maps: TokenMaps, title: str = "") -> Figure:
    """Crop, PAUP attention α, PAUP log σ², Grad-CAM and predicted vs true mask, side by side."""
    panels = [("crop", None, "gray")]
    if maps.alpha is not None:
        panels.append(("PAUP attention α", maps.alpha, "inferno"))
    if maps.patch_logvar is not None:
        panels.append(("PAUP patch log σ²", maps.patch_logvar, "viridis"))
    if maps.gradcam is not None:
        panels.append(("Grad-CAM (pose)", maps.gradcam, "jet"))
    show_mask = maps.mask_pred is not None
    fig = Figure(figsize=(2.9 * (len(panels) + show_mask), 3.0), dpi=100)
    axes = np.atleast_1d(fig.subplots(1, len(panels) + show_mask))
    for ax, (name, heat, cmap) in zip(axes, panels, strict=False):
        if heat is None:
            ax.imshow(maps.crop, cmap="gray", vmin=0, vmax=display_max(maps.crop, 1.0))
            ax.set_title(name, fontsize=9)
        else:
            _heat_panel(fig, ax, maps.crop, heat, name, cmap)
    if show_mask:
        _mask_panel(axes[-1], maps.mask_pred, maps.mask_true)
    for ax in axes:
        ax.set_axis_off()
    if title:
        fig.suptitle(title, fontsize=10, parse_math=False)  # a file name may hold '$'
    fig.tight_layout()
    return fig


def _mask_panel(ax, mask_pred: np.ndarray, mask_true: np.ndarray | None) -> None:
    """Predicted probability (grey) with the true mask's outline (cyan) on top."""
    ax.imshow(mask_pred, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    if mask_true is not None and mask_true.any() and not mask_true.all():
        ax.contour(mask_true, levels=[0.5], colors=[GT_COLOUR], linewidths=1.2)
    ax.set_title("mask: predicted, true outline", fontsize=9)


def save_png(fig: Figure, path: str | Path, dpi: int = 100) -> Path:
    """Write ``fig`` as PNG (creating folders) and release it; returns the path."""
    path = Path(path)
    with atomic_output(path) as f:
        fig.savefig(f, format="png", dpi=dpi)
    fig.clear()
    return path
