"""L_ent: the mask head's binary entropy (``paidvit adapt``'s label-free term)."""

from __future__ import annotations

import math

import pytest
import torch

from paidvit.config import load_config
from paidvit.errors import UserError
from paidvit.losses import mask_entropy


def test_values_by_hand():
    assert float(mask_entropy(torch.zeros(2, 1, 4, 4))) == pytest.approx(math.log(2))
    p = 0.2  # σ(z) = 0.2 everywhere: H = −0.2 log 0.2 − 0.8 log 0.8
    z = torch.full((1, 1, 3, 3), math.log(p / (1 - p)))
    want = -p * math.log(p) - (1 - p) * math.log(1 - p)
    assert float(mask_entropy(z)) == pytest.approx(want, rel=1e-6)


def test_finite_for_any_logit_and_pulls_towards_confidence():
    z = torch.tensor([-1e4, -3.0, 0.5, 1e4]).view(1, 1, 2, 2).requires_grad_()
    h = mask_entropy(z)
    h.backward()
    assert torch.isfinite(h) and torch.isfinite(z.grad).all() and float(h.detach()) >= 0
    # Descending the entropy pushes each logit away from 0 (towards a confident 0 or 1).
    assert z.grad[0, 0, 0, 0] >= 0 and z.grad[0, 0, 0, 1] > 0 and z.grad[0, 0, 1, 0] < 0


def test_entropy_weight_needs_a_mask_head():
    with pytest.raises(UserError, match=r"'loss.entropy' > 0 needs model.mask_head: true"):
        load_config(None, ["model.mask_head=false", "loss.mask=0", "loss.entropy=0.5"])
