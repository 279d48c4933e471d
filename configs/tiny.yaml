# Tiny CPU config: the full PAID-ViT (G3) on a small ViT at 64x64 input, for tests and
# smoke runs on a laptop. Override the stage with e.g. --set loss.ppc=0.
# Random init (no download: tests and CPU runs stay offline).
_base_: g3.yaml
model:
  backbone: {name: vit_tiny_patch16_224, pretrained: false, img_size: 64, drop_path_rate: 0.0}
  pose_head: {hidden_dim: 128, blocks: 1}
train:
  epochs: 2
  batch_size: 8
  base_lr: 2.0e-4
  warmup_epochs: 0.5
  ckpt_every_steps: 50
  log_every_steps: 5
  ema_decay: 0.99
data: {num_workers: 0}
eval: {batch_size: 16}
