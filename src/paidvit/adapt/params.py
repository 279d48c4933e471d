"""Which parameters ``paidvit adapt`` updates, and the objective it minimises.

``adapt.params`` is a list of :func:`fnmatch.fnmatchcase` patterns over the model's
parameter names (``paidvit.config.ADAPT_PARAMS`` by default: the normalisation affines
of the backbone, the pose head and the mask head); every other parameter is frozen.
The objective is :class:`~paidvit.losses.PaidVitObjective` with only the label-free
terms on: ``adapt.entropy · L_ent + adapt.ppc · L_ppc + adapt.se2 · L_se2``, the
consistency terms on every sample of the batch.
"""

from __future__ import annotations

import fnmatch
import logging
from dataclasses import replace

from torch import nn

from ..config import AdaptConfig, Config, LossConfig
from ..errors import UserError

logger = logging.getLogger(__name__)

SUPERVISED_TERMS: tuple[str, ...] = ("rot", "trans", "mid", "mask", "illum", "orth")
"""The objective's terms that read labels: all weighted 0 during adaptation."""


def select_parameters(model: nn.Module, patterns: list[str]) -> list[str]:
    """Names of the parameters that match a pattern; the others get ``requires_grad=False``.

    Raises :class:`UserError` when no parameter matches (naming the patterns). A pattern
    that matches nothing is logged (a head the model does not have).
    """
    names = [name for name, _ in model.named_parameters()]
    hits = {p: [n for n in names if fnmatch.fnmatchcase(n, p)] for p in patterns}
    for pattern, matched in hits.items():
        if not matched:
            logger.info("adapt.params: %r matches no parameter of this model", pattern)
    chosen = set().union(*hits.values())
    if not chosen:
        raise UserError(f"adapt.params: none of {patterns} matches a parameter of the "
                        "model (names as in model.named_parameters(), e.g. "
                        "'backbone.vit.norm.weight')")  # fmt: skip
    for name, param in model.named_parameters():
        param.requires_grad_(name in chosen)
    return [n for n in names if n in chosen]


def adapt_loss_config(cfg: Config, has_mask_head: bool, source: str) -> LossConfig:
    """The loss config of the adaptation objective (the label-free terms only).

    Raises :class:`UserError` for an entropy weight on a model without mask head (naming
    the terms that remain) or when every weight is 0.
    """
    a: AdaptConfig = cfg.adapt
    if a.entropy > 0 and not has_mask_head:
        remaining = [
            f"L_{n} (adapt.{n}={getattr(a, n)})" for n in ("ppc", "se2") if getattr(a, n) > 0
        ]
        rest = " and ".join(remaining) or "no term (set adapt.ppc or adapt.se2 > 0)"
        raise UserError(f"{source}: the model has no mask head, so the entropy term is "
                        f"unavailable; without it the objective is {rest}: "
                        "--set adapt.entropy=0")  # fmt: skip
    if a.entropy == a.ppc == a.se2 == 0:
        raise UserError("adapt.entropy, adapt.ppc and adapt.se2 are all 0: nothing to minimise")
    zeros = dict.fromkeys(SUPERVISED_TERMS, 0.0)
    return replace(cfg.loss, **zeros, entropy=a.entropy, ppc=a.ppc, se2=a.se2,
                   consistency_fraction=1.0, consistency_scale=a.consistency_scale,
                   consistency_split=a.consistency_split)  # fmt: skip
