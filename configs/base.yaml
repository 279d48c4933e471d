# The paper's protocol, shared by every variant (docs/conventions.md §8). The stages g0..g3 are short
# diffs on this file; values not named here are the schema defaults in paidvit/config.py.
model:
  backbone:
    # "timm ViT-B/16" with its ImageNet weights: the tag timm loads by default for
    # vit_base_patch16_224 (ImageNet-21k pretraining, ImageNet-1k fine-tuning at 224),
    # pinned so that a timm release with another default cannot change the protocol. The
    # input normalisation follows the tag (timm's pretrained_cfg: mean = std = 0.5).
    # Offline: model.backbone.weights=PATH (a local copy), or pretrained=false (random init).
    name: vit_base_patch16_224.augreg2_in21k_ft_in1k
    pretrained: true
    img_size: 224
train:
  epochs: 90
  batch_size: 24        # per GPU
  base_lr: 1.0e-4       # at global batch 32, scaled by sqrt(global batch / 32)
  seed: 42
  ema: true
