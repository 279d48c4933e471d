"""The official SPEED+ score and physical pose errors (docs/conventions.md §9).

One pure function per metric, numpy float64, batched over a leading image axis.
Quaternions are scalar-first wxyz; the sign is free. Per image:

* ``e_t = ‖t̂ − t‖ / ‖t‖``, set to 0 below :data:`TRANSLATION_ERROR_THRESHOLD`;
* ``e_q = 2 arccos |⟨q̂, q⟩|`` radians, set to 0 below
  :data:`ROTATION_ERROR_THRESHOLD_DEG` (in radians);
* ``score = e_t + e_q``; a domain's score is the mean over its images.

The zeroing applies to lightbox and sunlamp; synthetic validation is reported without it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .constants import ROTATION_ERROR_THRESHOLD_DEG, TRANSLATION_ERROR_THRESHOLD

ROTATION_ERROR_THRESHOLD_RAD: float = float(np.deg2rad(ROTATION_ERROR_THRESHOLD_DEG))


def _as_batch(x: ArrayLike, width: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must have shape (N, {width}), got {a.shape}")
    return a


def stable_norm(a: np.ndarray) -> np.ndarray:
    """Euclidean norms of the rows of ``a`` ``(N, k)`` → ``(N,)``, without overflow or
    underflow: each row is scaled by its largest magnitude first (‖(1e300, 1e300)‖ is
    1.41e300, not inf; ‖(1e-300, 0)‖ is 1e-300, not 0)."""
    scale = np.max(np.abs(a), axis=1)
    safe = np.where(scale > 0, scale, 1.0)
    return scale * np.linalg.norm(a / safe[:, None], axis=1)


def unit_quaternions(q: np.ndarray, name: str) -> np.ndarray:
    """Rows of ``q`` ``(N, 4)`` scaled to unit norm (stably, :func:`stable_norm`).

    Raises ValueError naming the first row that cannot be normalised (zero or non-finite).
    """
    scale = np.max(np.abs(q), axis=1)
    bad = ~(np.isfinite(scale) & (scale > 0))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name} row {i} cannot be normalised: {q[i].tolist()}")
    scaled = q / scale[:, None]
    return scaled / np.linalg.norm(scaled, axis=1, keepdims=True)


def translation_error_m(t_pred: ArrayLike, t_gt: ArrayLike) -> np.ndarray:
    """``E_t = ‖t̂ − t‖`` in metres, ``(N,)``."""
    tp, tg = _as_batch(t_pred, 3, "t_pred"), _as_batch(t_gt, 3, "t_gt")
    return stable_norm(tp - tg)


def relative_translation_error(
    t_pred: ArrayLike, t_gt: ArrayLike, apply_threshold: bool
) -> np.ndarray:
    """Official ``e_t = ‖t̂ − t‖ / ‖t‖`` ``(N,)``, zeroed below 2.173e-3 if ``apply_threshold``."""
    tg = _as_batch(t_gt, 3, "t_gt")
    e = translation_error_m(t_pred, tg) / stable_norm(tg)
    if apply_threshold:
        e = np.where(e < TRANSLATION_ERROR_THRESHOLD, 0.0, e)
    return e


def rotation_error_rad(q_pred: ArrayLike, q_gt: ArrayLike) -> np.ndarray:
    """``2 arccos |⟨q̂, q⟩|`` in radians ``(N,)``, for (re-normalised) wxyz quaternions.

    Raises ValueError for a quaternion that cannot be normalised (zero or non-finite).
    """
    qp = unit_quaternions(_as_batch(q_pred, 4, "q_pred"), "q_pred")
    qg = unit_quaternions(_as_batch(q_gt, 4, "q_gt"), "q_gt")
    dot = np.clip(np.abs(np.sum(qp * qg, axis=1)), 0.0, 1.0)
    return 2.0 * np.arccos(dot)


def official_rotation_error(
    q_pred: ArrayLike, q_gt: ArrayLike, apply_threshold: bool
) -> np.ndarray:
    """Official ``e_q`` (radians) ``(N,)``, zeroed below 0.169° if ``apply_threshold``."""
    e = rotation_error_rad(q_pred, q_gt)
    if apply_threshold:
        e = np.where(e < ROTATION_ERROR_THRESHOLD_RAD, 0.0, e)
    return e


@dataclass(frozen=True)
class PoseScores:
    """Per-image errors ``(N,)``: official e_t, e_q (rad), score, and E_t (m), E_R (deg)."""

    e_t: np.ndarray
    e_q: np.ndarray
    score: np.ndarray
    E_t_m: np.ndarray
    E_R_deg: np.ndarray
    thresholds_applied: bool

    def summary(self) -> dict[str, float]:
        """Means (the official domain score is ``score_mean``), medians and the count."""
        out: dict[str, float] = {"count": int(self.score.size)}
        for name in ("e_t", "e_q", "score", "E_t_m", "E_R_deg"):
            values = getattr(self, name)
            out[f"{name}_mean"] = float(np.mean(values)) if values.size else float("nan")
            out[f"{name}_median"] = float(np.median(values)) if values.size else float("nan")
        return out


def speed_score(
    q_pred: ArrayLike, t_pred: ArrayLike, q_gt: ArrayLike, t_gt: ArrayLike, apply_thresholds: bool
) -> PoseScores:
    """All per-image errors of conventions §9 for N images (quaternions wxyz, translations in m)."""
    e_t = relative_translation_error(t_pred, t_gt, apply_thresholds)
    e_q = official_rotation_error(q_pred, q_gt, apply_thresholds)
    return PoseScores(
        e_t=e_t,
        e_q=e_q,
        score=e_t + e_q,
        E_t_m=translation_error_m(t_pred, t_gt),
        E_R_deg=np.rad2deg(rotation_error_rad(q_pred, q_gt)),
        thresholds_applied=apply_thresholds,
    )


def domain_score(
    q_pred: ArrayLike, t_pred: ArrayLike, q_gt: ArrayLike, t_gt: ArrayLike, apply_thresholds: bool
) -> dict[str, float]:
    """Summary of :func:`speed_score` over one domain (``score_mean`` is the official score)."""
    return speed_score(q_pred, t_pred, q_gt, t_gt, apply_thresholds).summary()
