"""The anchor of an adaptation: the base model's translation on the same crops.

Label-free, nothing holds the predicted translation where the supervised training left
it: entropy and the consistency terms compare the adapted model only with itself, and on
the lab's gap its depth drifts while rotation barely moves (docs/benchmarks.md). The
anchor keeps a frozen copy of the base model and adds ``adapt.anchor · L_anchor``,

    L_anchor = SmoothL1_β(U_adapted, U_base),  β = :data:`ANCHOR_BETA`,

over the plain view's translation outputs ``U = (Ux, Uy, Uz)`` (the crop-normalised
centre and log-depth of docs/conventions.md §5; the rotation outputs stay free), the base
model run without gradient on exactly the images the adapted model sees.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import nn

from ..data.batch import PoseBatch
from ..losses import PaidVitObjective
from ..losses.objective import LossOutput

ANCHOR_BETA = 0.01
"""Smooth-L1 transition of L_anchor, in U's units (crop fractions and log-depth: 1 %)."""


class AnchoredObjective:
    """``objective`` plus ``weight · L_anchor`` against a frozen copy of ``base`` (taken
    now, before any update); reported as the term ``anchor``."""

    def __init__(self, objective: PaidVitObjective, base: nn.Module, weight: float) -> None:
        self.objective, self.weight = objective, weight
        self.base = copy.deepcopy(base).eval().requires_grad_(False) if weight > 0 else None

    def __call__(self, model: nn.Module, batch: PoseBatch) -> LossOutput:
        loss = self.objective(model, batch)
        if self.base is None:
            return loss
        with torch.no_grad():
            reference = self.base(batch.plain.image, with_mask=False, with_aux=False).pose[:, :3]
        anchor = F.smooth_l1_loss(loss.output.pose[:, :3], reference, beta=ANCHOR_BETA)
        terms = {**loss.terms, "anchor": anchor.detach()}
        return LossOutput(loss.total + self.weight * anchor, terms, loss.output)
