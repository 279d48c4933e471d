"""PaidVitObjective: view wiring, one forward pass, weights, the batch fraction."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from paidvit.losses import PaidVitObjective
from paidvit.models import PaidVitOutput, build_model
from tests.models.synthetic import NUM_ILLUM, make_batch, tiny_config

IMG, MASK = 32, 8


class LookupModel(nn.Module):
    """Predicts a stored pose per image, identified by the value of its first pixel."""

    def __init__(self, table: dict[int, torch.Tensor]) -> None:
        super().__init__()
        self.table = table
        self.offset = nn.Parameter(torch.zeros(9))
        self.calls: list[int] = []
        self.grad_enabled: list[bool] = []

    def forward(self, image, with_mask=None, with_aux=None, aux_count=None):
        self.calls.append(image.shape[0])
        self.grad_enabled.append(torch.is_grad_enabled())
        ids = image[:, 0, 0, 0].round().long().tolist()
        pose = torch.stack([self.table[i] for i in ids]) + self.offset
        return PaidVitOutput(pose=pose, z_pose=pose)


def _tag(batch):
    """Give every image of every view a unique id and return id → its exact targets."""
    table, next_id = {}, 0
    for view in (batch.plain, batch.weak, batch.rotated):
        for i in range(view.image.shape[0]):
            view.image[i, 0, 0, 0] = next_id
            table[next_id] = torch.cat((view.U[i], view.r6d[i]))
            next_id += 1
    return table


def _supervised_only(cfg):
    for name in ("mask", "illum", "orth"):
        setattr(cfg.loss, name, 0.0)
    return cfg


def test_exact_predictions_give_zero_loss_on_every_view():
    cfg = _supervised_only(tiny_config("configs/g3.yaml", "model.nll=false"))
    cfg.loss.consistency_fraction = 1.0
    batch = make_batch(4, IMG, MASK)
    model = LookupModel(_tag(batch))
    loss = PaidVitObjective(cfg.loss, cfg.model)(model, batch)
    assert set(loss.terms) == {"rot", "trans", "mid", "ppc", "se2"}
    for name, value in loss.terms.items():
        assert value.item() < 1e-4, name
    assert model.calls == [4, 8]  # the weak teacher, then one forward over plain + rotated
    assert model.grad_enabled == [False, True]


def test_plain_view_is_the_ppc_student_and_the_weak_view_its_teacher():
    cfg = _supervised_only(tiny_config("configs/g3.yaml", "model.nll=false"))
    for name in ("rot", "trans", "mid", "se2"):
        setattr(cfg.loss, name, 0.0)
    batch = make_batch(4, IMG, MASK)
    table = _tag(batch)
    for i in range(4):  # the weak view predicts the plain view's targets: no disagreement
        table[4 + i] = table[i]
    model = LookupModel(table)
    loss = PaidVitObjective(cfg.loss, cfg.model)(model, batch)
    assert set(loss.terms) == {"ppc"} and loss.terms["ppc"].item() < 1e-6
    table[4] = table[4] + torch.tensor([0.05, 0, 0, 0, 0, 0, 0, 0, 0])  # teacher moves: ppc > 0
    loss = PaidVitObjective(cfg.loss, cfg.model)(model, batch)
    loss.total.backward()
    assert loss.terms["ppc"].item() > 1e-3 and model.offset.grad.abs().sum() > 0


def test_rotated_view_is_read_in_its_own_frame():
    cfg = _supervised_only(tiny_config("configs/g3.yaml", "model.nll=false"))
    batch = make_batch(4, IMG, MASK)
    table = _tag(batch)
    B = 4
    for i in range(B):  # predict the plain targets for the rotated images: wrong by θ
        table[2 * B + i] = table[i]
    loss = PaidVitObjective(cfg.loss, cfg.model)(LookupModel(table), batch)
    assert loss.terms["se2"].item() > 1e-2 and loss.terms["ppc"].item() < 1e-4


def test_total_is_the_weighted_sum_and_zero_weights_are_skipped():
    cfg = tiny_config("configs/g3.yaml", "loss.rot=2.5", "loss.ppc=0", "loss.orth=0.5")
    torch.manual_seed(0)
    model = build_model(cfg.model, NUM_ILLUM).train()
    loss = PaidVitObjective(cfg.loss, cfg.model)(model, make_batch(3, IMG, MASK))
    assert "ppc" not in loss.terms
    weights = {n: getattr(cfg.loss, n) for n in loss.terms}
    expected = sum(weights[n] * v for n, v in loss.terms.items())
    torch.testing.assert_close(loss.total.detach(), expected)
    assert all(not v.requires_grad for v in loss.terms.values())
    assert loss.output.pose.shape == (3, 9) and loss.output.mask_logits.shape[0] == 3


@pytest.mark.parametrize(("fraction", "k"), [(0.5, 3), (0.2, 1), (1.0, 5)])
def test_consistency_fraction_sets_the_extra_views(fraction, k):
    cfg = _supervised_only(tiny_config("configs/g3.yaml", f"loss.consistency_fraction={fraction}"))
    batch = make_batch(5, IMG, MASK)
    model = LookupModel(_tag(batch))
    PaidVitObjective(cfg.loss, cfg.model)(model, batch)
    assert model.calls == [k, 5 + k]


def test_views_missing_from_the_batch_are_skipped():
    cfg = tiny_config("configs/g3.yaml")
    torch.manual_seed(0)
    model = build_model(cfg.model, NUM_ILLUM).eval()
    batch = make_batch(2, IMG, MASK, weak=False, rotated=False)
    loss = PaidVitObjective(cfg.loss, cfg.model)(model, batch)  # e.g. a validation batch
    assert set(loss.terms) == {"rot", "trans", "mid", "mask", "illum", "orth"}


def test_concatenated_forward_equals_separate_forwards():
    cfg = tiny_config("configs/g3.yaml")
    torch.manual_seed(0)
    model = build_model(cfg.model, NUM_ILLUM).eval()
    a, b = torch.randn(2, 3, IMG, IMG), torch.randn(3, 3, IMG, IMG)
    joint = model(torch.cat((a, b)), with_mask=True, with_aux=True)
    alone = model(a, with_mask=True, with_aux=True)
    for name, value in vars(alone).items():
        torch.testing.assert_close(getattr(joint, name)[:2], value, atol=1e-5, rtol=1e-5)


def test_missing_model_outputs_are_an_error():
    cfg = tiny_config("configs/g3.yaml")
    batch = make_batch(2, IMG, MASK)
    with pytest.raises(ValueError, match="loss.mask"):
        PaidVitObjective(cfg.loss, cfg.model)(LookupModel(_tag(batch)), batch)
