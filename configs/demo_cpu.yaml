# The CPU demo recipe (`make demo` / `paidvit demo` without a GPU): the full PAID-ViT (G3,
# every loss term on, default weights) on a hybrid ViT-Ti whose ResNet stem gives the
# convolutional bias that learns fastest from scratch at this budget, on 96-px crops.
# Found by measurement on 2 CPU cores: docs/demo.md lists every experiment. The demo
# sets train.max_steps and train.epochs itself (800 steps of 16 images). Random init: the
# demo shows what the method learns from scratch, offline.
_base_: g3.yaml
model:
  backbone: {name: vit_tiny_r_s16_p8_224, pretrained: false, img_size: 96, drop_path_rate: 0.0}
  pose_head: {hidden_dim: 256, blocks: 1}
  mask_channels: 64
train:
  batch_size: 16
  base_lr: 1.0e-3       # ×√(16/32): 7.1e-4 actual; the plain ViTs plateau above ~2e-4
  warmup_epochs: 0.3
  ema_decay: 0.99
  log_every_steps: 10
  ckpt_every_steps: 100
  val_every_epochs: 1
data:
  num_workers: 1
  wide_crop_prob: 0.0   # no whole-image crops: g3_localize.yaml's 0.25 cost too much here
eval: {batch_size: 64, domains: [validation]}
