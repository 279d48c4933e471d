"""L_anchor: the adapted model's translation held to a frozen copy of the base model's."""

from __future__ import annotations

import pytest
import torch

from paidvit.adapt.anchor import AnchoredObjective
from paidvit.losses import PaidVitObjective
from tests.losses.test_objective import IMG, MASK, LookupModel, _supervised_only, _tag
from tests.models.synthetic import make_batch, tiny_config


def _setup(weight: float):
    cfg = _supervised_only(tiny_config("configs/g3.yaml", "model.nll=false"))
    for name in ("rot", "trans", "mid", "ppc"):
        setattr(cfg.loss, name, 0.0)
    batch = make_batch(4, IMG, MASK)
    model = LookupModel(_tag(batch))
    return AnchoredObjective(PaidVitObjective(cfg.loss, cfg.model), model, weight), model, batch


def test_the_anchor_is_the_base_as_it_was_and_holds_only_the_translation():
    objective, model, batch = _setup(weight=2.0)
    assert objective(model, batch).terms["anchor"].item() == 0.0
    with torch.no_grad():  # the adapted model moves; the frozen copy does not
        model.offset[:] = torch.tensor([0.0, 0.0, 0.5, 0.3, 0.0, 0.0, 0.0, 0.3, 0.0])
    loss = objective(model, batch)
    # Smooth-L1 (β 0.01) of the depth output moved by 0.5, mean over (Ux, Uy, Uz)
    assert loss.terms["anchor"].item() == pytest.approx((0.5 - 0.005) / 3, rel=1e-6)
    assert torch.allclose(loss.total, loss.terms["se2"] + 2.0 * loss.terms["anchor"])
    loss.total.backward()
    assert model.offset.grad[2] > 0  # pulled back towards the base's depth
    assert not any(p.requires_grad for p in objective.base.parameters())


def test_weight_zero_adds_nothing_and_keeps_no_copy():
    objective, model, batch = _setup(weight=0.0)
    assert objective.base is None and "anchor" not in objective(model, batch).terms
