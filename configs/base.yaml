# The paper's protocol, shared by every variant (docs/conventions.md §8). The stages g0..g3 are short
# diffs on this file; values not named here are the schema defaults in paidvit/config.py.
model:
  backbone:
    name: vit_base_patch16_224
    img_size: 224
train:
  epochs: 90
  batch_size: 24        # per GPU
  base_lr: 1.0e-4       # at global batch 32, scaled by sqrt(global batch / 32)
  seed: 42
  ema: true
