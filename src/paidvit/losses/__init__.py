"""The PAID-ViT training objective: one module per term, combined by :class:`PaidVitObjective`.

Public API::

    objective = PaidVitObjective(cfg.loss, cfg.model)
    loss = objective(model, batch)      # LossOutput(total, terms, output)
    loss.total.backward(); log(loss.terms)   # rot, trans, mid, mask, illum, orth, ppc, se2, entropy
"""

from .entropy import mask_entropy
from .illum import illum_loss
from .keypoints import keypoint_disagreement, project_keypoints
from .mask import mask_loss
from .mid import mid_nll_loss, mid_smooth_l1_loss
from .objective import TERM_NAMES, LossOutput, PaidVitObjective
from .orth import orth_loss
from .ppc import ppc_loss
from .rotation import rotation_loss
from .se2 import se2_loss
from .translation import translation_loss

__all__ = [
    "TERM_NAMES",
    "LossOutput",
    "PaidVitObjective",
    "illum_loss",
    "keypoint_disagreement",
    "mask_entropy",
    "mask_loss",
    "mid_nll_loss",
    "mid_smooth_l1_loss",
    "orth_loss",
    "ppc_loss",
    "project_keypoints",
    "rotation_loss",
    "se2_loss",
    "translation_loss",
]
