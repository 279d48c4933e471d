"""IDTD streams, PAUP against its direct formula, and SPM (training only)."""

from __future__ import annotations

import math

import pytest
import torch

from paidvit.models import PAUP, StochasticPatchMasking, TokenStreams

B, N, C = 3, 7, 16


def _direct_paup(paup: PAUP, cls, patches, logvar_offset=None):
    """docs/conventions.md §6 written out: per-patch keys and values, softmax, weighted sum."""
    q = paup.q(cls)  # (B, C)
    k = patches @ paup.k.weight.T  # (B, N, C)
    v = paup.v(patches)  # (B, N, C)
    logvar = paup.uncertainty(patches).squeeze(-1)
    if logvar_offset is not None:
        logvar = logvar + logvar_offset
    logits = (k * q[:, None]).sum(-1) / math.sqrt(C) - 0.5 * logvar
    alpha = torch.softmax(logits, dim=-1)
    return (alpha[..., None] * v).sum(1), alpha, logvar


def test_paup_equals_the_direct_formula():
    torch.manual_seed(0)
    paup = PAUP(C).double().eval()
    cls, patches = torch.randn(B, C, dtype=torch.float64), torch.randn(B, N, C, dtype=torch.float64)
    pooled, alpha, logvar = paup(cls, patches)
    ref_pooled, ref_alpha, ref_logvar = _direct_paup(paup, cls, patches)
    torch.testing.assert_close(pooled, ref_pooled)
    torch.testing.assert_close(alpha, ref_alpha)
    torch.testing.assert_close(logvar, ref_logvar)
    torch.testing.assert_close(alpha.sum(-1), torch.ones(B, dtype=torch.float64))


def test_larger_predicted_variance_gets_smaller_weight_at_equal_affinity():
    torch.manual_seed(1)
    paup = PAUP(C).double().eval()
    with torch.no_grad():
        paup.k.weight.zero_()  # every patch has the same affinity q·k_j = 0
    cls, patches = torch.randn(B, C, dtype=torch.float64), torch.randn(B, N, C, dtype=torch.float64)
    _, alpha, logvar = paup(cls, patches)
    assert logvar.std() > 0.01  # the test needs distinct variances
    order_alpha = alpha.argsort(dim=-1)
    order_var = (-logvar).argsort(dim=-1)
    assert torch.equal(order_alpha, order_var)
    # and exactly α_i / α_j = exp(−½ (log σ²_i − log σ²_j))
    ratio = alpha[:, :, None] / alpha[:, None, :]
    torch.testing.assert_close(ratio, torch.exp(-0.5 * (logvar[:, :, None] - logvar[:, None, :])))


def test_spm_is_inactive_in_eval_and_adds_beta_in_training():
    torch.manual_seed(2)
    beta = 3.0
    paup = PAUP(C, StochasticPatchMasking(p=0.5, beta=beta)).double()
    cls, patches = torch.randn(B, C, dtype=torch.float64), torch.randn(B, N, C, dtype=torch.float64)
    reference = PAUP(C).double()
    reference.load_state_dict(paup.state_dict())
    paup.eval()
    for _ in range(2):
        torch.testing.assert_close(paup(cls, patches), reference.eval()(cls, patches))
    paup.train()
    _, alpha_eval, logvar = reference(cls, patches)
    _, alpha_train, logvar_train = paup(cls, patches)
    torch.testing.assert_close(logvar_train, logvar)  # the head's prediction is reported pre-SPM
    # log(α_train/α_eval) = −½ β m_j + const: two levels β/2 apart
    shift = torch.log(alpha_train / alpha_eval)
    shift = shift - shift.max(dim=-1, keepdim=True).values
    masked = shift < -0.25 * beta
    torch.testing.assert_close(shift[masked], torch.full_like(shift[masked], -0.5 * beta))
    torch.testing.assert_close(shift[~masked], torch.zeros_like(shift[~masked]))
    assert masked.any()


def test_spm_masks_about_p_of_the_patches():
    spm = StochasticPatchMasking(p=0.2, beta=4.0).train()
    out = spm(torch.zeros(200, 100))
    assert set(out.unique().tolist()) == {0.0, 4.0}
    assert abs((out > 0).float().mean().item() - 0.2) < 0.02
    assert torch.equal(spm.eval()(out), out)
    with pytest.raises(ValueError):
        StochasticPatchMasking(p=1.5, beta=1.0)


def test_token_streams_are_token_wise():
    streams = TokenStreams(C, hidden_ratio=0.5).eval()
    tokens = torch.randn(B, N, C)
    S, l = streams.structure(tokens), streams.illumination(tokens)
    assert S.shape == l.shape == (B, N, C)
    torch.testing.assert_close(streams.structure(tokens[:, 2:3]), S[:, 2:3])
    assert not torch.allclose(S, l)
