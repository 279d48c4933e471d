"""PAID-ViT: backbone, IDTD with PAUP and SPM, heads, and the model class (docs/conventions.md §6).

Public API::

    model = build_model(cfg.model, num_illum_targets=len(ILLUM_TARGET_NAMES))
    out = model(image)                       # PaidVitOutput, same type in train and eval
    R_cam_obj, t_cam_obj = model.recover(out.pose, K, dist, crop)
    mean, std = backbone_mean_std(cfg.model.backbone)   # no download, no build
    path = resolve_weights(cfg.model.backbone)          # the starting weights (None: random)
"""

from .backbone import VitBackbone, backbone_mean_std, count_parameters
from .heads import POSE_DIM, IllumHead, MaskHead, PoseHead
from .idtd import PAUP, StochasticPatchMasking, TokenStreams
from .paidvit import PaidViT, PaidVitOutput, build_model, check_model_config, output_to_pose
from .pretrained import describe_init, resolve_weights, weights_tag, without_pretrained_weights

__all__ = [
    "PAUP",
    "POSE_DIM",
    "IllumHead",
    "MaskHead",
    "PaidViT",
    "PaidVitOutput",
    "PoseHead",
    "StochasticPatchMasking",
    "TokenStreams",
    "VitBackbone",
    "backbone_mean_std",
    "build_model",
    "check_model_config",
    "count_parameters",
    "describe_init",
    "output_to_pose",
    "resolve_weights",
    "weights_tag",
    "without_pretrained_weights",
]
