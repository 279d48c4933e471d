"""The PAID-ViT training objective ``L = Σ_k w_k L_k`` (docs/conventions.md §7), outside the model.

:class:`PaidVitObjective` runs the model on the views a :class:`~paidvit.data.PoseBatch`
carries, recovers the poses with :func:`paidvit.models.output_to_pose` and returns the
weighted total and every term by name. A term with weight 0 is not computed.

* plain view (full augmentation, every sample): L_rot, L_trans, L_mid (Smooth-L1, or
  NLL when the model predicts log-variances), L_mask, L_illum, L_orth, and the label-free
  L_ent (mask entropy, off in training); it is also the student of L_ppc on its first
  ⌈f·B⌉ samples (f = ``consistency_fraction``);
* weak view (first ⌈f·B⌉ samples): the L_ppc teacher, run without gradient;
* rotated view (full augmentation, first ⌈f·B⌉ samples): L_se2 against the plain view,
  detached.

The views with gradient (plain, rotated) go through **one** forward pass over the
concatenated images (exactly equivalent to separate passes: nothing in the model mixes
samples; the mask and auxiliary heads run on the plain view only); the weak teacher
runs first in its own forward under ``torch.no_grad()``, which costs about a third of a
forward-and-backward. L_ppc and L_se2 are computed when the batch carries their view
(training batches of G3); an evaluation batch with only the plain view gives the other
terms. L_ent, L_ppc and L_se2 read no label: with every other weight 0 the objective
runs on unlabelled views (``paidvit adapt``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from ..config import LossConfig, ModelConfig
from ..data.batch import PoseBatch, PoseView
from ..models import PaidVitOutput, output_to_pose
from .entropy import mask_entropy
from .illum import illum_loss
from .mask import mask_loss
from .mid import mid_nll_loss, mid_smooth_l1_loss
from .orth import orth_loss
from .ppc import ppc_loss
from .rotation import rotation_loss
from .se2 import se2_loss
from .translation import translation_loss

TERM_NAMES: tuple[str, ...] = (
    "rot", "trans", "mid", "mask", "illum", "orth", "ppc", "se2", "entropy",
)  # fmt: skip
"""Names of the terms, as in :class:`paidvit.config.LossConfig` and in the logs."""


@dataclass
class LossOutput:
    """``total``: the weighted sum (with graph); ``terms``: each computed term, unweighted
    and detached, by name; ``output``: the model's output on the plain view."""

    total: Tensor
    terms: dict[str, Tensor]
    output: PaidVitOutput


def _first(out: PaidVitOutput, n: int) -> PaidVitOutput:
    """The first ``n`` samples of every field of an output."""
    return PaidVitOutput(**{k: (None if v is None else v[:n]) for k, v in vars(out).items()})


def _required(value: Tensor | None, term: str, what: str) -> Tensor:
    if value is None:
        raise ValueError(f"loss.{term} > 0 but the model returned no {what}")
    return value


class PaidVitObjective:
    """``L = Σ_k w_k L_k`` over the batch's views; weights and Smooth-L1 betas from ``loss_cfg``.

    ``model_cfg`` gives the rotation target and depth reference used to recover poses.
    """

    def __init__(self, loss_cfg: LossConfig, model_cfg: ModelConfig) -> None:
        self.cfg = loss_cfg
        self.weights = {name: float(getattr(loss_cfg, name)) for name in TERM_NAMES}
        self.rotation_target = model_cfg.rotation_target
        self.depth_ref_m = model_cfg.depth_ref_m

    def _on(self, name: str) -> bool:
        return self.weights[name] > 0

    def _recover(self, pose: Tensor, view: PoseView, n: int) -> tuple[Tensor, Tensor]:
        return output_to_pose(
            pose, view.K[:n], view.dist[:n], view.crop[:n], self.rotation_target, self.depth_ref_m
        )

    def _extra_views(self, batch: PoseBatch) -> tuple[PoseView | None, PoseView | None, int]:
        B = batch.plain.image.shape[0]
        k = min(B, math.ceil(self.cfg.consistency_fraction * B))
        weak = batch.weak if self._on("ppc") and batch.weak is not None else None
        rotated = batch.rotated if self._on("se2") and batch.rotated is not None else None
        return weak, rotated, k

    @torch.no_grad()
    def _teacher(self, model: nn.Module, weak: PoseView, k: int) -> tuple[Tensor, Tensor]:
        """The weak view's recovered pose on its first ``k`` samples (no graph)."""
        out = model(weak.image[:k], with_mask=False, with_aux=False)
        return self._recover(out.pose, weak, k)

    def __call__(self, model: nn.Module, batch: PoseBatch) -> LossOutput:
        plain = batch.plain
        B = plain.image.shape[0]
        weak, rotated, k = self._extra_views(batch)
        teacher = None if weak is None else self._teacher(model, weak, k)
        images = [plain.image] + ([rotated.image[:k]] if rotated is not None else [])
        out_all: PaidVitOutput = model(
            torch.cat(images) if len(images) > 1 else plain.image,
            with_mask=self._on("mask") or self._on("entropy"),
            with_aux=self._on("illum") or self._on("orth"),
            aux_count=B,
        )
        out = _first(out_all, B) if len(images) > 1 else out_all
        R, t = self._recover(out.pose, plain, B)
        terms = self._plain_terms(out, plain, R, t)
        camera = (plain.K[:k], plain.dist[:k], plain.crop[:k])  # the plain view's, first k
        form = (self.cfg.kpt_beta, self.cfg.consistency_scale, self.cfg.consistency_split)
        if teacher is not None:
            terms["ppc"] = ppc_loss(R[:k], t[:k], *teacher, *camera, *form)
        if rotated is not None:
            R_r, t_r = self._recover(out_all.pose[B : B + k], rotated, k)
            if batch.theta_rad is None:
                raise ValueError("a batch with a rotated view needs theta_rad")
            theta = batch.theta_rad[:k]
            terms["se2"] = se2_loss(R_r, t_r, theta, R[:k], t[:k], *camera, *form)
        total = sum((self.weights[n] * v for n, v in terms.items()), out.pose.new_zeros(()))
        return LossOutput(total, {n: v.detach() for n, v in terms.items()}, out)

    def _plain_terms(
        self, out: PaidVitOutput, view: PoseView, R: Tensor, t: Tensor
    ) -> dict[str, Tensor]:
        """The supervised terms, L_orth and L_ent on the plain view (weight > 0 only)."""
        cfg, terms = self.cfg, {}
        if self._on("rot"):
            terms["rot"] = rotation_loss(R, view.R_cam_obj)
        if self._on("trans"):
            terms["trans"] = translation_loss(t, view.t_cam_obj, cfg.trans_beta_m)
        if self._on("mid"):
            target = torch.cat((view.U, view.r6d), dim=-1)  # (B, 9)
            if out.pose_logvar is not None:
                terms["mid"] = mid_nll_loss(
                    out.pose, out.pose_logvar, target, cfg.nll_logvar_min, cfg.nll_logvar_max
                )
            else:
                terms["mid"] = mid_smooth_l1_loss(out.pose, target, cfg.mid_beta)
        if self._on("mask"):
            logits = _required(out.mask_logits, "mask", "mask logits")
            terms["mask"] = mask_loss(logits, view.mask, view.has_mask)
        if self._on("entropy"):
            terms["entropy"] = mask_entropy(_required(out.mask_logits, "entropy", "mask logits"))
        if self._on("illum"):
            pred = _required(out.illum, "illum", "illumination predictions")
            terms["illum"] = illum_loss(pred, view.illum, cfg.illum_beta)
        if self._on("orth"):
            S = _required(out.tokens_s, "orth", "structure tokens")
            terms["orth"] = orth_loss(S, _required(out.tokens_l, "orth", "illumination tokens"))
        return terms
